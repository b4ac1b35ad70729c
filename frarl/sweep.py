"""Sweeps: the paper's grid (systems x methods x seeds) on a process pool or a Ray cluster.

Each grid cell is an independent training run in ``OUT/<system>_<method>/seed_<s>/``, trained
and then evaluated on the test and random scenarios. A sweep is restartable: finished runs are
skipped, interrupted runs resume from their last checkpoint. When all tasks are done, the
results are aggregated over seeds (mean and sample std per system and method) into
``OUT/summary.csv`` and the Markdown report ``OUT/report/report.md``.

Backends: ``local`` runs tasks in a :class:`concurrent.futures.ProcessPoolExecutor` with
``spawn`` workers (each process pins torch to one thread, so K workers use K cores); ``ray``
submits the same task function to a Ray cluster (``address``: ``auto``, ``ray://host:port`` or
None for a local instance). Ray is an optional extra, imported only when used.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import multiprocessing
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from frarl.training.config import METHODS, SYSTEMS, TrainConfig, config_from_dict, config_to_dict
from mtlfalsify.errors import ConfigError, MissingDependencyError, did_you_mean


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """One grid cell: a resolved config (as plain data, so it pickles) and its run folder."""

    config: dict[str, Any]
    out: str

    @property
    def label(self) -> str:
        """``system/method/seed`` for progress messages."""
        c = self.config
        return f"{c['system']}/{c['method']}/seed {c['seed']}"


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


def plan_sweep(
    base: TrainConfig,
    out: str | Path,
    *,
    seeds: int | Sequence[int],
    methods: str | Sequence[str] = METHODS,
    systems: str | Sequence[str] = SYSTEMS,
    total_steps: int | None = None,
) -> list[SweepTask]:
    """The grid of tasks: ``base`` with system, method and seed replaced per cell.

    Args:
        base: Config every cell starts from (hyper-parameters are shared by all methods, as
            in the paper).
        out: Sweep folder.
        seeds: A count n (seeds 0..n-1) or explicit seeds.
        methods: Methods, comma-separated or a list.
        systems: Systems, comma-separated or a list.
        total_steps: Optional override of ``base.total_steps``.
    """
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    if not seed_list:
        raise ConfigError("a sweep needs at least one seed")
    tasks = []
    for system in _parse_list(systems, SYSTEMS, "system"):
        for method in _parse_list(methods, METHODS, "method"):
            for seed in seed_list:
                data = config_to_dict(base)
                data.update(method=method, system=system, seed=int(seed))
                if total_steps is not None:
                    data["total_steps"] = total_steps
                config_from_dict(data)  # validate before any process starts
                folder = Path(out) / f"{system}_{method}" / f"seed_{seed}"
                tasks.append(SweepTask(data, str(folder)))
    return tasks


def run_task(task: SweepTask) -> dict[str, Any]:
    """Train (or resume, or skip if finished) one cell, then evaluate it; return its metrics.

    Runs in a worker process; imports the training stack lazily so spawning is cheap.
    """
    from frarl.training.post import evaluate_run, saved_evaluation
    from frarl.training.trainer import train

    cfg = config_from_dict(task.config)
    train(cfg, task.out, resume_if_exists=True, progress=False)
    metrics = {
        name: saved_evaluation(task.out, name) or evaluate_run(task.out, name)
        for name in ("test", "random")
    }
    return {
        "system": cfg.system,
        "method": cfg.method,
        "seed": cfg.seed,
        "out": task.out,
        **metrics,
    }


def _run_local(tasks: Sequence[SweepTask], workers: int, report: Callable[[str], None]) -> list:
    """Run tasks on a spawn-based process pool; failures are reported, not fatal."""
    results = []
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(run_task, t): t for t in tasks}
        for future in cf.as_completed(futures):
            task = futures[future]
            try:
                results.append(future.result())
                report(f"done {task.label}")
            except Exception as exc:  # one failed cell must not lose the others' results
                report(f"FAILED {task.label}: {exc}")
    return results


def _run_ray(
    tasks: Sequence[SweepTask], address: str | None, report: Callable[[str], None]
) -> list:
    """Run tasks as Ray remote functions (one CPU each)."""
    try:
        import ray
    except ImportError:
        raise MissingDependencyError("ray", "ray") from None
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_task)
    refs = {remote.remote(t): t for t in tasks}
    results = []
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        task = refs[done[0]]
        try:
            results.append(ray.get(done[0]))
            report(f"done {task.label}")
        except Exception as exc:  # a failed remote task surfaces as RayTaskError
            report(f"FAILED {task.label}: {exc}")
    return results


def run_sweep(
    tasks: Sequence[SweepTask],
    out: str | Path,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    report: Callable[[str], None] | None = None,
) -> Path:
    """Run every task, then aggregate over seeds into ``summary.csv`` and a Markdown report.

    Returns:
        The path of ``OUT/report/report.md``.

    Raises:
        ConfigError: On an unknown backend or a non-positive worker count.
        MissingDependencyError: For ``backend="ray"`` without Ray installed.
    """
    from frarl.reporting import aggregate, find_runs, write_report

    def say(message: str) -> None:
        print(message, file=sys.stderr)

    report = report or say
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend '{backend}'{did_you_mean(backend, ('local', 'ray'))}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if backend == "ray":
        _run_ray(tasks, address, report)
    else:
        _run_local(tasks, workers, report)
    existing = [t.out for t in tasks if (Path(t.out) / "config.yaml").is_file()]
    if not existing:
        raise ConfigError(f"{out}: every sweep task failed; see the messages above")
    runs = find_runs(existing)
    frames = []
    for scenarios in ("test", "random"):
        agg = aggregate(runs, scenarios)
        if not agg.empty:
            frames.append(agg.assign(scenarios=scenarios).reset_index())
    if frames:
        import pandas as pd

        pd.concat(frames).to_csv(out / "summary.csv", index=False)
    return write_report(existing, out / "report")
