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


def load_run_policy(out: str | Path, **options: Any) -> tuple[TrainConfig, Any]:
    """The config and final PPO agent of a run (latest checkpoint if it has no final model).

    ``options`` are the run's World options (:mod:`frarl.world_options`; the car-following
    ``standstill="hold"`` replaces the run's ``env.standstill``: the same policy tested in the
    other world, issue 12), applied to the returned config by the World's ``with_options``.

    Raises:
        ConfigError: If ``out`` is not a run folder, has neither model nor checkpoint, holds
            a symbolic link or a damaged status, config or policy (naming the file), or an
            option the run's World does not take or a bad value of one.
    """
    run = RunFolder(Path(out))
    run.read_status()  # refuses a folder with a link in it, and a damaged status
    cfg = run.read_config()
    world = world_of(cfg)
    cfg = world.with_options(cfg, options)
    return cfg, world.load_policy(policy_file(run), cfg)


def policy_file(run: RunFolder) -> Path:
    """The run's final ``model.zip``, else its latest checkpoint's."""
    return run.model if run.model.is_file() else ckpt.latest_checkpoint(run) / "model.zip"


def evaluate_run(
    out: str | Path,
    scenarios: str,
    *,
    n: int | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Evaluate a run's policy on ``test`` or ``random`` scenarios; return the metrics dict.

    With the full set (``n`` None) the metrics are also written to
    ``evaluation/<scenarios>.json``, so reports only ever show full-set numbers; ``n`` draws a
    fixed subset (``evaluation.seed``). ``options`` are the run's World options
    (:mod:`frarl.world_options`), and the World names the file they save under
    (``evaluation_name``): the car-following ``standstill`` (the other standstill world) and
    ``shield`` (the policy behind the safety shield, a labelled baseline) save as
    ``evaluation/<scenarios>_<standstill>_shield.json`` and the like, never as the policy's
    own.

    A user-env run has one set, ``test``: ``n`` (default ``evaluation.n_scenarios``) seeded
    draws from its search space (:meth:`frarl.training.world.World.evaluate`);
    with ``n`` None the metrics of that set are saved as ``evaluation/test.json``, as above.

    Raises:
        ConfigError: On a bad run folder, an option the run's World does not take, or
            ``random`` or no search space on a user-env run.
    """
    cfg, model = load_run_policy(out, **options)
    world = world_of(cfg)
    metrics = world.evaluate(cfg, model, scenarios, n=n, options=options)
    metrics["steps"] = int(model.num_timesteps)
    if n is None:
        run = RunFolder(Path(out))
        name = world.evaluation_name(run.read_config(), scenarios, options)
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
    **options: Any,
) -> dict[str, Any]:
    """Falsify a run's deterministic policy ``runs`` times; save every result and a summary.

    Each run is an independent falsifier run (seed ``seed + i``) that stops at its first
    counterexample, with the run config's spec, (unless given) method and budget, and the
    search space, closed loop and policy the run's World makes with ``options``
    (:mod:`frarl.world_options`; a user-env run has its ``falsification.space`` and
    :func:`frarl.gym_loop.closed_loop_of`'s loop; a car-following one takes ``space="rich"``,
    ``standstill`` and ``shield``).
    Results go to ``<folder>/run_<i>/``
    (``result.json``, ``trace.csv``,
    ``spec.mtl``: ``mtlfalsify check trace.csv spec.mtl`` confirms a counterexample) and
    ``<folder>/summary.json``; ``folder`` defaults to the World's ``falsification_folder``
    (the run's ``falsification/``; a car-following shielded policy's ``falsification_shield/``)
    and the summary records the World's ``summary_fields`` (the space; a car-following run's
    standstill world and shield).

    Returns:
        The summary: n_runs, n_falsified, min_robustness, simulations (total), wall time.

    The folder is written whole or not at all (:func:`frarl.output_folder.staged_folder`);
    ``force`` replaces an existing one only if it holds nothing but such results, at any
    depth (:data:`~frarl.training.run_folder.FALSIFICATION_LAYOUT`). With
    ``workers`` > 1 the runs go to a process pool, or with ``backend="ray"`` to a Ray cluster
    at ``address`` (:func:`frarl.training.falsify_jobs.run_jobs`); the results, which come back
    to this process and are written here, equal the serial ones.

    Raises:
        ConfigError: If ``runs`` < 1, an option is one the run's World does not take or has a
            bad value, or the output folder exists and ``force`` is false.
        WriteError: If the folder cannot be written (full disk, read-only), with the path.
    """
    if runs < 1:
        raise ConfigError(f"runs must be >= 1, got {runs}")
    cfg, model = load_run_policy(out, **options)
    world = world_of(cfg)
    f = cfg.falsification
    budget = f.budget if budget is None else budget
    method = method or f.method
    run = RunFolder(Path(out))
    default = world.falsification_folder(run, options)
    target = Path(folder) if folder is not None else default
    _, spec, _ = world.falsification_problem(cfg, model, options)  # a bad space: before work
    job = FalsifyJob(
        config_to_dict(cfg), policy_file(run).read_bytes(), method, budget, 0, options=options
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
            **world.summary_fields(cfg, options),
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
