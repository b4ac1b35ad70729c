"""Sweeps: a grid (methods x seeds, and systems for car following) on a process pool or Ray.

Each grid cell is an independent training run in ``OUT/<cell>/seed_<s>/``, trained and then
evaluated the way ``frarl train`` evaluates a run at its end (:func:`evaluation_sets`): a
car-following cell on the test and random scenarios, a user-env cell (``env: {id: ...}``) on
its ``test`` set (seeded draws from ``falsification.space``). A cell is named after what the
sweep sets in it: ``<system>_<method>`` for car following (the config's ``system`` is replaced
per cell), ``<name>_<method>`` for a user env, where ``name`` is the config file's stem
(``frarl sweep frarl/examples/pendulum.yaml``: ``pendulum_ppo``, ``pendulum_frarl``). A sweep
is restartable: finished runs are skipped, interrupted runs resume from their last checkpoint.
When all tasks are done, the results of the cells that finished are aggregated over seeds
(mean and sample std per system and method) into ``OUT/summary.csv`` and the Markdown report
``OUT/report/report.md``.

One outcome on both backends: every cell that fails is reported (``FAILED <cell>/seed <s>:
<reason>``), the others' folders and the report of them are kept, and :func:`run_sweep` then
raises :class:`SweepFailed` (``frarl sweep`` exits 1; 2 when no cell finished and every
failure was bad input, an :class:`~mtlfalsify.errors.MtlError` such as an env that cannot be
made).

Backends: ``local`` runs tasks in a :class:`concurrent.futures.ProcessPoolExecutor` with
``spawn`` workers (each process pins torch to one thread, so K workers use K cores), which
train straight into the sweep folder. ``ray`` runs them on a Ray cluster (``address``:
``HOST:PORT``, ``ray://HOST:PORT``, ``auto`` or None for a local instance), at most
``workers`` at once, as :func:`run_task_packed`: a worker trains in its own temporary folder
and returns frarl's files of the run folder as bytes (also when the cell failed after
training started), which the driver merges into its copy under ``OUT``
(:func:`frarl.run_transfer.unpack_folder`: frarl's files replaced in one rename, a user's
files kept); the driver
sends frarl's files of its copy of a cell (finished: skipped; interrupted under the pool:
resumed) with the task, so a cluster needs no shared file system and a rerun skips what came
back. The job's ``runtime_env`` ships this checkout's packages to every node
(:func:`default_runtime_env`). An unreachable ``address`` fails within ``connect_timeout``
seconds. Ray is an optional extra, imported only when used.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import multiprocessing
import re
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from frarl.ray_backend import connect_ray, default_runtime_env, ray_map
from frarl.run_transfer import check_cell_folder, pack_folder, unpack_folder
from frarl.training.config import (
    METHODS,
    SYSTEMS,
    TrainConfig,
    config_from_dict,
    config_to_dict,
    override,
    run_label,
)
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError, MtlError, did_you_mean


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """One grid cell: a resolved config (as plain data, so it pickles) and its run folder."""

    config: dict[str, Any]
    out: str

    @property
    def label(self) -> str:
        """``<cell>/seed <s>`` for progress messages (the cell: the run folder's parent)."""
        return f"{Path(self.out).parent.name}/seed {self.config['seed']}"


@dataclasses.dataclass(frozen=True)
class CellFailure:
    """A cell that did not finish: its label, the reason, and whether it was bad input."""

    label: str
    message: str
    bad_input: bool


class SweepFailed(MtlError):
    """Some cells of a sweep failed; the others' results (and ``report``) were kept.

    Attributes:
        failures: The failed cells, in grid order.
        report: ``OUT/report/report.md`` of the cells that finished (None if none did).
        exit_code: 1, or 2 when no cell finished and every failure was bad input.
    """

    def __init__(self, failures: Sequence[CellFailure], report: Path | None, n_tasks: int):
        self.failures = list(failures)
        self.report = report
        self.exit_code = 2 if report is None and all(f.bad_input for f in failures) else 1
        shown = "; ".join(f"{f.label}: {f.message}" for f in self.failures[:3])
        more = f"; and {len(self.failures) - 3} more (above)" if len(self.failures) > 3 else ""
        super().__init__(f"{len(self.failures)} of {n_tasks} sweep cells failed: {shown}{more}")


def _parse_list(text: str | Sequence[str], allowed: Sequence[str], what: str) -> list[str]:
    """Split ``a,b`` (or take a list) and check every entry against ``allowed``."""
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    for item in items:
        if item not in allowed:
            known = ", ".join(allowed)
            raise ConfigError(
                f"unknown {what} '{item}'{did_you_mean(item, allowed)} (known: {known})"
            )
    return items


def cell_prefix(base: TrainConfig, name: str | None) -> str | None:
    """What a user-env cell's name starts with (None for car following: ``<system>``).

    ``name`` (the config file's stem), else the env id, with characters other than letters,
    digits, ``.``, ``-`` and ``_`` replaced by ``_`` (``frarl/Pendulum-v0``:
    ``frarl_Pendulum-v0``).
    """
    if base.env.id is None:
        return None
    return re.sub(r"[^\w.-]+", "_", name or base.env.id).strip("._") or "env"


def plan_sweep(
    base: TrainConfig,
    out: str | Path,
    *,
    seeds: int | Sequence[int],
    methods: str | Sequence[str] = METHODS,
    systems: str | Sequence[str] | None = None,
    total_steps: int | None = None,
    steps_label: str = "total_steps",
    name: str | None = None,
) -> list[SweepTask]:
    """The grid of tasks: ``base`` with method, seed (and system) replaced per cell.

    Args:
        base: Config every cell starts from (hyper-parameters are shared by all methods, as
            in the paper).
        out: Sweep folder.
        seeds: A count n (seeds 0..n-1) or explicit seeds.
        methods: Methods, comma-separated or a list.
        systems: Car following: systems, comma-separated or a list (default: all). A
            user-env config (``env.id``) has none and refuses them.
        total_steps: Optional override of ``base.total_steps``.
        steps_label: How errors name ``total_steps`` (the CLI passes ``--steps``).
        name: The config's name (its file stem): a user-env cell is ``<name>_<method>``
            (default: the env id, :func:`cell_prefix`).

    Raises:
        ConfigError: An unknown method or system, no seed, systems for a user env, or a cell
            whose config is invalid (a method that needs a key the config lacks).
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    if not seed_list:
        raise ConfigError("a sweep needs at least one seed")
    prefix = cell_prefix(base, name)
    if prefix is not None and systems is not None:
        raise ConfigError(
            f"--systems: a config on env.id {base.env.id} has no system (its cells are "
            f"{prefix}_<method>); leave --systems out"
        )
    system_list = (
        [None] if prefix is not None else _parse_list(systems or SYSTEMS, SYSTEMS, "system")
    )
    method_list = _parse_list(methods, METHODS, "method")
    tasks = []
    for system in system_list:
        for method in method_list:
            cell = f"{prefix}_{method}" if system is None else f"{system}_{method}"
            for seed in seed_list:
                data = config_to_dict(base)
                data.update(method=method, seed=int(seed), **({"system": system} if system else {}))
                cfg = override(  # validate before any process starts
                    config_from_dict(data, where=f"sweep cell {cell}"),
                    total_steps=total_steps,
                    where="command line" if steps_label.startswith("--") else "<sweep>",
                    labels={"total_steps": steps_label},
                )
                folder = Path(out) / cell / f"seed_{seed}"
                tasks.append(SweepTask(config_to_dict(cfg), str(folder)))
    return tasks


def run_task(task: SweepTask) -> dict[str, Any]:
    """Train (or resume, or skip if finished) one cell, then evaluate it; return its metrics.

    The evaluation sets are ``frarl train``'s (the World's ``evaluation_sets``: test and random
    for car following, test for a scenario env with a spec and a search space).
    Runs in a worker process; imports the training stack lazily so spawning is cheap.
    """
    from frarl.training.post import evaluate_run, saved_evaluation
    from frarl.training.trainer import train
    from frarl.training.world import world_of

    cfg = config_from_dict(task.config)
    # force: a cell's folder without status.json (empty, or killed before it wrote one)
    # starts over; create_run_folder still refuses one of the user's
    train(cfg, task.out, resume_if_exists=True, force=True, progress=False)
    metrics = {
        name: saved_evaluation(task.out, name) or evaluate_run(task.out, name)
        for name in world_of(cfg).evaluation_sets(cfg)
    }
    return {
        "system": run_label(cfg),
        "method": cfg.method,
        "seed": cfg.seed,
        "out": task.out,
        **metrics,
    }


def run_cell(task: SweepTask) -> dict[str, Any]:
    """:func:`run_task`, its failure returned as ``{"error": ..., "bad_input": ...}``.

    Both backends run this, so a failure reads the same on both (and no exception object
    has to survive pickling back to the driver).
    """
    try:
        return run_task(task)
    except Exception as exc:  # one failed cell must not lose the others' results
        return _failure(exc)


def _failure(exc: BaseException) -> dict[str, Any]:
    from frarl.cli import missing_rl_dependency

    cause = getattr(exc, "cause", None) or exc  # a RayTaskError wraps the worker's exception
    missing = missing_rl_dependency(cause) if isinstance(cause, ImportError) else None
    if missing is not None:  # the node lacks the rl extra: an install to fix, as in the CLI
        return {"error": missing, "bad_input": True}
    bad = isinstance(cause, MtlError)
    return {"error": str(cause) if bad else f"{type(cause).__name__}: {cause}", "bad_input": bad}


def _run_local(tasks: Sequence[SweepTask], workers: int, report: Callable[[str], None]) -> list:
    """Run tasks on a spawn-based process pool; the outcome of each, in task order."""
    outcomes: list[dict[str, Any]] = [{}] * len(tasks)
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(run_cell, t): i for i, t in enumerate(tasks)}
        for future in cf.as_completed(futures):
            index = futures[future]
            try:
                outcomes[index] = future.result()
            except Exception as exc:  # the worker died (killed, out of memory)
                outcomes[index] = _failure(exc)
            _say_outcome(tasks[index], outcomes[index], report)
    return outcomes


def _say_outcome(task: SweepTask, outcome: dict[str, Any], report: Callable[[str], None]) -> None:
    if "error" in outcome:
        report(f"FAILED {task.label}: {outcome['error']}")
    else:
        report(f"done {task.label}")


def run_task_packed(task: SweepTask, archive: bytes | None) -> tuple[dict[str, Any], bytes | None]:
    """:func:`run_cell` on a node that does not share the driver's disk (a Ray worker).

    The run trains in a temporary folder on the worker, seeded with ``archive`` (the
    driver's copy of an interrupted or finished run, so it resumes or is skipped), and
    frarl's files of the run folder come back to the driver as bytes with the outcome, also
    when the cell failed after training began (None if no run folder was made).
    """
    with tempfile.TemporaryDirectory(prefix="frarl-sweep-") as tmp:
        local = Path(tmp) / "run"
        if archive is not None:
            unpack_folder(archive, local)
        outcome = run_cell(dataclasses.replace(task, out=str(local)))
        if "error" in outcome:  # name the driver's folder, not the worker's
            outcome = {**outcome, "error": outcome["error"].replace(str(local), task.out)}
        else:
            outcome = {**outcome, "out": task.out}
        return outcome, pack_folder(local) if local.is_dir() else None


def _run_ray(
    tasks: Sequence[SweepTask], workers: int, ray: Any, report: Callable[[str], None]
) -> list:
    """Run tasks as Ray tasks, at most ``workers`` at once; run folders come back as bytes.

    Each task gets frarl's files of the driver's copy of its run folder (if any) and returns
    its run folder's, which :func:`unpack_folder` merges into the task's ``out`` on the
    driver's disk: nothing is read from a worker's disk, so it works on a cluster without a
    shared file system.
    """
    calls = [(t, pack_folder(t.out) if Path(t.out).is_dir() else None) for t in tasks]
    outcomes: list[dict[str, Any]] = [{}] * len(tasks)
    for index, result in ray_map(ray, run_task_packed, calls, workers):
        task = tasks[index]
        if isinstance(result, Exception):  # the task itself failed (a worker died)
            outcome = _failure(result)
        else:
            outcome, archive = result
            if archive is not None:
                try:
                    unpack_folder(archive, task.out)
                except MtlError as exc:
                    outcome = _failure(exc)
        outcomes[index] = outcome
        _say_outcome(task, outcome, report)
    return outcomes


def run_sweep(
    tasks: Sequence[SweepTask],
    out: str | Path,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    connect_timeout: float = 10.0,
    runtime_env: dict[str, Any] | None = None,
    report: Callable[[str], None] | None = None,
) -> Path:
    """Run every task, then aggregate over seeds into ``summary.csv`` and a Markdown report.

    Args:
        tasks: From :func:`plan_sweep`.
        out: The sweep folder.
        workers: Runs trained at once (processes, or Ray tasks in flight).
        backend: ``local`` (process pool) or ``ray``.
        address: Ray cluster (``HOST:PORT``, ``ray://HOST:PORT``, ``auto``; None: a local
            instance, or the one this process already initialised).
        connect_timeout: Seconds to wait for the Ray cluster.
        runtime_env: Ray runtime environment of the job (default :func:`default_runtime_env`:
            this checkout's packages go to every node); unused if this process already
            called ``ray.init``.
        report: Called with one progress line per finished task (default: stderr).

    Returns:
        The path of ``OUT/report/report.md``.

    Raises:
        ConfigError: On an unknown backend, a non-positive worker count or an unreachable Ray
            cluster (before any cell runs).
        SweepFailed: When any cell failed, after the report of the others was written.
        MissingDependencyError: For ``backend="ray"`` without Ray installed.
    """

    def say(message: str) -> None:
        print(message, file=sys.stderr)

    report = report or say
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend '{backend}'{did_you_mean(backend, ('local', 'ray'))}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    outcomes: list[dict[str, Any]] = [{}] * len(tasks)
    runnable = []
    for index, task in enumerate(tasks):
        try:
            check_cell_folder(task.out)
            runnable.append(index)
        except MtlError as exc:
            outcomes[index] = _failure(exc)
            _say_outcome(task, outcomes[index], report)
    todo = [tasks[i] for i in runnable]
    if backend == "ray":
        ray = connect_ray(address, connect_timeout, runtime_env or default_runtime_env())
        ran = _run_ray(todo, workers, ray, report) if todo else []
    else:
        ran = _run_local(todo, workers, report) if todo else []
    for index, outcome in zip(runnable, ran, strict=True):
        outcomes[index] = outcome
    failures = [
        CellFailure(t.label, o["error"], o["bad_input"])
        for t, o in zip(tasks, outcomes, strict=True)
        if "error" in o
    ]
    finished = [t.out for t, o in zip(tasks, outcomes, strict=True) if "error" not in o]
    path = _write_summary(finished, out) if finished else None
    if failures:
        raise SweepFailed(failures, path, len(tasks))
    assert path is not None
    return path


def _write_summary(runs_out: Sequence[str], out: Path) -> Path:
    """``OUT/summary.csv`` and ``OUT/report/`` of the finished cells."""
    from frarl.reporting import aggregate, find_runs, write_report

    runs = find_runs(runs_out)
    frames = []
    for scenarios in ("test", "random"):
        agg = aggregate(runs, scenarios)
        if not agg.empty:
            frames.append(agg.assign(scenarios=scenarios).reset_index())
    if frames:
        import pandas as pd

        text = pd.concat(frames).to_csv(index=False)
        atomic_write_text(out / "summary.csv", text, overwrite=True)
    return write_report(runs_out, out / "report", force=True)
