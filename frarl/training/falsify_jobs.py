"""Independent falsifier runs of one policy: in this process, on a process pool, or on Ray.

``frarl falsify RUN --runs N`` is N independent falsifier runs (seeds ``seed + i``) of the same
deterministic policy. A :class:`FalsifyJob` carries everything one run needs as plain data (the
resolved config and the bytes of ``model.zip``), so it runs the same on any node; the
:class:`~mtlfalsify.falsify.base.FalsificationResult` comes back to the caller as an object,
which writes it (no worker writes or reads files of the run). Results are returned in job
order and equal the serial ones exactly: each run depends only on its seed.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import multiprocessing
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from frarl.training.config import config_from_dict
from mtlfalsify.errors import ConfigError, did_you_mean
from mtlfalsify.falsify.base import FalsificationResult

BACKENDS = ("local", "ray")


@dataclasses.dataclass(frozen=True)
class FalsifyJob:
    """One falsifier run of a policy.

    Attributes:
        config: The run's resolved config as plain data (:func:`config_to_dict`).
        model: The bytes of the policy's ``model.zip``.
        method: Falsifier name.
        budget: Simulations at most.
        seed: Falsifier seed.
        options: The run's World options (:mod:`frarl.world_options`: the search space,
            policy and closed loop the World's ``falsification_problem`` makes of them).
    """

    config: dict[str, Any]
    model: bytes
    method: str
    budget: int
    seed: int
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def run_job(job: FalsifyJob) -> FalsificationResult:
    """Run one falsifier run (it stops at its first counterexample) of the job's policy.

    The system and spec are the run config's, as in training; the search space, closed loop
    and policy are what the run's World makes of the job's options
    (:mod:`frarl.training.world`, for every kind of run).
    """
    from frarl.training.world import world_of
    from mtlfalsify.falsify.run import falsify

    cfg = config_from_dict(job.config)
    world = world_of(cfg)
    with tempfile.TemporaryDirectory(prefix="frarl-policy-") as tmp:
        path = Path(tmp) / "model.zip"  # SB3 loads from a path; a private scratch copy
        path.write_bytes(job.model)
        model = world.load_policy(path, cfg)
    system, spec, space = world.falsification_problem(cfg, model, job.options)
    return falsify(
        system,
        spec,
        space,
        method=job.method,
        budget=job.budget,
        seed=job.seed,
        # the options the config gives this falsifier (a portfolio entry's, or those of its
        # one method); another --method: the falsifier's defaults
        options=cfg.falsification.options_of(job.method),
    )


def run_jobs(
    jobs: Sequence[FalsifyJob],
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    connect_timeout: float = 10.0,
) -> list[FalsificationResult]:
    """Run every job; return the results in job order.

    Args:
        jobs: The falsifier runs.
        workers: Runs at once: 1 runs them here one after the other; more use a spawn
            process pool (``local``) or that many Ray tasks in flight (``ray``).
        backend: ``local`` or ``ray``.
        address: Ray cluster address (see :func:`frarl.ray_backend.connect_ray`).
        connect_timeout: Seconds to wait for the Ray cluster.

    Raises:
        ConfigError: Unknown backend, ``workers`` < 1, unreachable cluster, or a run that
            failed on a worker (its message).
        MissingDependencyError: ``backend="ray"`` without Ray.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend '{backend}'{did_you_mean(backend, BACKENDS)}")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if backend == "ray":
        from frarl.ray_backend import connect_ray, default_runtime_env, ray_map

        ray = connect_ray(address, connect_timeout, default_runtime_env())
        results: list[Any] = [None] * len(jobs)
        for index, outcome in ray_map(ray, run_job, [(j,) for j in jobs], workers):
            if isinstance(outcome, Exception):
                raise ConfigError(f"falsifier run {index} failed on a Ray worker: {outcome}")
            results[index] = outcome
        return results
    if workers == 1 or len(jobs) <= 1:
        return [run_job(j) for j in jobs]
    from frarl.training.ppo import use_one_torch_thread

    context = multiprocessing.get_context("spawn")  # K processes x 1 torch thread = K cores
    with cf.ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=use_one_torch_thread
    ) as pool:
        return list(pool.map(run_job, jobs))
