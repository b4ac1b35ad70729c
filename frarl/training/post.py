"""Commands on a finished (or checkpointed) run: evaluate its policy, falsify its policy.

Both use the run's final policy (``model.zip``, else the latest checkpoint's) with
deterministic actions, as the paper does for evaluation and falsification, on any run: what
differs between a scenario env (``env: {id: ...}``) and a client's system is the run's World
(:mod:`frarl.training.world`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from frarl.output_folder import staged_folder
from frarl.training import checkpoint as ckpt
from frarl.training.config import TrainConfig, config_to_dict
from frarl.training.falsify_jobs import FalsifyJob, run_jobs
from frarl.training.run_folder import (
    FALSIFICATION_LAYOUT,
    STATUS_FINISHED,
    RunFolder,
    read_json,
    write_json,
)
from frarl.training.world import world_of
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError


def load_run_policy(out: str | Path, standstill: str | None = None) -> tuple[TrainConfig, Any]:
    """The config and final PPO agent of a run (latest checkpoint if it has no final model).

    ``standstill`` (``reverse`` or ``hold``) replaces the run's ``env.standstill`` in the
    returned config: the same policy tested in the other world (issue 12).

    Raises:
        ConfigError: If ``out`` is not a run folder, has neither model nor checkpoint, holds
            a symbolic link or a damaged status, config or policy (naming the file), or
            ``standstill`` is given for a user-env run or is not a standstill model.
    """
    run = RunFolder(Path(out))
    run.read_status()  # refuses a folder with a link in it, and a damaged status
    cfg = run.read_config()
    world = world_of(cfg)
    if standstill is not None:
        cfg = world.with_standstill(cfg, standstill)
    return cfg, world.load_policy(policy_file(run), cfg)


def policy_file(run: RunFolder) -> Path:
    """The run's final ``model.zip``, else its latest checkpoint's."""
    return run.model if run.model.is_file() else ckpt.latest_checkpoint(run) / "model.zip"


def evaluate_run(
    out: str | Path,
    scenarios: str,
    *,
    n: int | None = None,
    standstill: str | None = None,
    shield: bool = False,
) -> dict[str, Any]:
    """Evaluate a run's policy on ``test`` or ``random`` scenarios; return the metrics dict.

    With the full set (``n`` None) the metrics are also written to
    ``evaluation/<scenarios>.json``, so reports only ever show full-set numbers; ``n`` draws a
    fixed subset (``evaluation.seed``). ``standstill`` evaluates a car-following policy in the
    other standstill world (the World's ``with_standstill``); unless it is the run's own, the
    full-set metrics go to ``evaluation/<scenarios>_<standstill>.json`` instead. ``shield``
    evaluates the car-following policy behind the safety shield (a labelled baseline,
    :meth:`frarl.car_following.training.world.CarFollowingWorld.policy`): the metrics record
    ``"shield": true`` and are saved with ``_shield`` appended to the name
    (``evaluation/test_shield.json``, ``evaluation/test_hold_shield.json``), never as the policy's
    own.

    A user-env run has one set, ``test``: ``n`` (default ``evaluation.n_scenarios``) seeded
    draws from its search space (:meth:`frarl.training.world.World.evaluate`);
    with ``n`` None the metrics of that set are saved as ``evaluation/test.json``, as above.

    Raises:
        ConfigError: On a bad run folder, or ``random``, ``shield`` or no search space on a
            user-env run.
    """
    cfg, model = load_run_policy(out, standstill)
    world = world_of(cfg)
    metrics = world.evaluate(cfg, model, scenarios, n=n, shield=shield)
    metrics["steps"] = int(model.num_timesteps)
    if n is None:
        run = RunFolder(Path(out))
        name = world.evaluation_name(run.read_config(), scenarios, standstill, shield)
        write_json(run.evaluation(name), metrics)
    return metrics


def saved_evaluation(out: str | Path, scenarios: str) -> dict[str, Any] | None:
    """The saved full-set metrics of a finished run, if they belong to its final policy."""
    run = RunFolder(Path(out))
    path = run.evaluation(scenarios)
    status = run.read_status()
    if not path.is_file() or status.get("state") != STATUS_FINISHED:
        return None
    try:
        metrics = read_json(path, "evaluation metrics")
    except ConfigError:  # damaged: frarl's own file, evaluated again and replaced
        return None
    if not isinstance(metrics, dict):
        return None
    return metrics if metrics.get("steps") == status.get("steps") else None


def falsify_run(
    out: str | Path,
    *,
    runs: int = 5,
    budget: int | None = None,
    method: str | None = None,
    seed: int = 0,
    folder: str | Path | None = None,
    force: bool = False,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    connect_timeout: float = 10.0,
    space: str = "train",
    standstill: str | None = None,
    shield: bool = False,
) -> dict[str, Any]:
    """Falsify a run's deterministic policy ``runs`` times; save every result and a summary.

    Each run is an independent falsifier run (seed ``seed + i``) that stops at its first
    counterexample, with the run config's spec, (unless given) method and budget, and the
    search space ``space`` (``train``: the config's; ``rich``: issue 12's richer one,
    :data:`frarl.car_following.training.envs.SPACES`; a user-env run has only ``train``, its
    ``falsification.space``, and its closed loop is :func:`frarl.gym_loop.closed_loop_of`'s).
    Results go to ``<folder>/run_<i>/``
    (``result.json``, ``trace.csv``,
    ``spec.mtl``: ``mtlfalsify check trace.csv spec.mtl`` confirms a counterexample) and
    ``<folder>/summary.json``; ``folder`` defaults to the run's ``falsification/``.
    ``standstill`` falsifies a car-following policy in the other standstill world
    (the World's ``with_standstill``; the summary records the one used). ``shield`` falsifies the
    car-following policy behind the safety shield (a labelled baseline,
    :meth:`frarl.car_following.training.world.CarFollowingWorld.policy`): ``folder`` defaults to the
    run's ``falsification_shield/`` and the summary records ``"shield": true``.

    Returns:
        The summary: n_runs, n_falsified, min_robustness, simulations (total), wall time.

    The folder is written whole or not at all (:func:`frarl.output_folder.staged_folder`);
    ``force`` replaces an existing one only if it holds nothing but such results, at any
    depth (:data:`~frarl.training.run_folder.FALSIFICATION_LAYOUT`). With
    ``workers`` > 1 the runs go to a process pool, or with ``backend="ray"`` to a Ray cluster
    at ``address`` (:func:`frarl.training.falsify_jobs.run_jobs`); the results, which come back
    to this process and are written here, equal the serial ones.

    Raises:
        ConfigError: If ``runs`` < 1, ``space`` is unknown, ``shield`` is asked for a
            user-env run, or the output folder exists and ``force`` is false.
        WriteError: If the folder cannot be written (full disk, read-only), with the path.
    """
    if runs < 1:
        raise ConfigError(f"runs must be >= 1, got {runs}")
    cfg, model = load_run_policy(out, standstill)
    f = cfg.falsification
    budget = f.budget if budget is None else budget
    method = method or f.method
    run = RunFolder(Path(out))
    default = run.root / "falsification_shield" if shield else run.falsification_dir
    target = Path(folder) if folder is not None else default
    # a bad space (or a shield on a user env) fails before any work
    _, spec, _ = world_of(cfg).falsification_problem(cfg, model, space, shield)
    job = FalsifyJob(
        config_to_dict(cfg),
        policy_file(run).read_bytes(),
        method,
        budget,
        0,
        space=space,
        shield=shield,
    )
    jobs = [dataclasses.replace(job, seed=seed + i) for i in range(runs)]
    with staged_folder(target, force=force, ours=FALSIFICATION_LAYOUT) as staging:
        results = run_jobs(
            jobs, workers=workers, backend=backend, address=address, connect_timeout=connect_timeout
        )
        for i, result in enumerate(results):
            result.save(staging / f"run_{i}", force=True)
        summary = {
            "schema_version": 1,
            "policy_steps": int(model.num_timesteps),
            "method": method,
            "budget": budget,
            "spec": spec.name,
            "space": space,
            **world_of(cfg).summary_fields(cfg),
            **({"shield": True} if shield else {}),
            "n_runs": runs,
            "n_falsified": sum(r.falsified for r in results),
            "min_robustness": min(r.robustness for r in results),
            "simulations": sum(r.simulations for r in results),
            "wall_time_s": sum(r.wall_time for r in results),
            "runs": [
                {
                    "folder": f"run_{i}",
                    "falsified": r.falsified,
                    "robustness": r.robustness,
                    "simulations": r.simulations,
                }
                for i, r in enumerate(results)
            ],
        }
        atomic_write_text(
            staging / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n"
        )
    return summary
