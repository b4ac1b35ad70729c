"""FRARL in a car-following run: the run config's :class:`frarl.FrarlCallback` and its pool.

``frarl train`` builds the same public callback a user passes to ``PPO.learn`` (Algorithm 1,
:mod:`frarl.callback`), from the run config: the spec of the run's system (eq. 9), the search
space of eq. (7) (x0 = the leader's initial gap and velocity, u = its acceleration as control
points; or several named spaces, ``falsification.spaces``), the schedule, the falsifier
settings and issue 12's replay options. The native VecEnv offers the batched closed
loop (``closed_loop_system``) and the pool hook (``set_scenario_pool``), so nothing here is
specific to the trainer. Each round appends a row to ``falsification_log.csv``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from frarl.callback import FrarlCallback
from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, start_gap_floor
from frarl.car_following.scenarios.base import ScenarioSet
from frarl.car_following.training.config import CarFollowingConfig
from frarl.car_following.training.envs import closed_loop_system, search_space, spec_for
from frarl.counterexamples import CounterexamplePool, find_counterexamples
from frarl.training.falsification import callback_options
from frarl.training.run_folder import RunFolder


def frarl_callback(cfg: CarFollowingConfig, run: RunFolder | None = None) -> FrarlCallback:
    """The FRARL callback of a run config (logging rounds to the run folder, if given)."""
    f = cfg.falsification
    return FrarlCallback(
        spec_for(cfg),
        [search_space(f, name) for name in f.spaces],
        **callback_options(cfg, None if run is None else run.falsification_log),
    )


def pool_scenarios(pool: dict[str, Any] | None) -> ScenarioSet | None:
    """A callback pool as the car-following scenarios the env plays (None while empty)."""
    from frarl.car_following.scenarios.adversarial import scenarios_from_values

    return None if pool is None else scenarios_from_values(pool)


def load_checkpoint_pool(path: str | Path, capacity: int) -> CounterexamplePool:
    """A checkpoint's ``pool.npz``: the callback's pool, or the ScenarioSet of older versions.

    Checkpoints written before FRARL became :class:`frarl.FrarlCallback` hold the pool as the
    env's scenarios (``gap0``, ``lead_accel``, ...); they are turned back into what the search
    space decodes (``gap_offset`` above the start floor, ``a_lead`` with its last sample
    repeated to the space's T), so such runs still resume (the gaps up to float rounding).
    """
    with np.load(path) as data:
        legacy = "lead_accel" in data.files
    if not legacy:
        return CounterexamplePool.load(path, capacity)
    old = ScenarioSet.load(path)
    floor = start_gap_floor(old.v_ego0, old.v_lead0, DEFAULT_PARAMS)
    accel = np.asarray(old.lead_accel, dtype=np.float64)
    pool = CounterexamplePool(capacity)
    pool.add(
        {
            "gap_offset": np.maximum(old.gap0 - floor, 0.0),
            "v_lead0": old.v_lead0,
            "a_lead": np.concatenate([accel, accel[:, -1:]], axis=1),
        }
    )
    return pool


def falsify_policy(
    policy: Any, cfg: CarFollowingConfig, *, n_scenarios: int, seed: int
) -> tuple[ScenarioSet | None, dict[str, Any]]:
    """One FRARL round on a car-following policy: up to ``n_scenarios`` counterexamples.

    Returns:
        The verified counterexamples as a ScenarioSet (None if none was found) and the cost
        record of :func:`frarl.counterexamples.find_counterexamples`.
    """
    f = cfg.falsification
    found, cost = find_counterexamples(
        closed_loop_system(policy, cfg.system),
        spec_for(cfg),
        search_space(f),
        n=n_scenarios,
        method=f.method,
        budget=f.budget,
        max_runs=f.max_runs,
        seed=seed,
        options=f.options,
    )
    return pool_scenarios(found), cost
