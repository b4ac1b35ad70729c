"""Scenario sets a run trains and is evaluated on, chosen by its ``env`` section.

The sets, by name (the section is a
:class:`~frarl.car_following.training.config.CarFollowingEnvConfig`):

- ``train``: the training split of the dataset (synthetic naturalistic by default, or HighD).
- ``test``: the test split (28,037 scenarios at the paper's dataset size).
- ``random``: random scenarios (leader accelerations uniform in a range), as many as the test
  split, drawn from a fixed seed so every run and every method meets the same ones.

Learning curves use fixed subsets of ``test`` and ``random`` (:func:`fixed_subset`), chosen by
the evaluation seed, so the curves of different seeds and methods are comparable point for
point.
"""

from __future__ import annotations

import numpy as np

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, place_leader
from frarl.car_following.scenarios.base import ScenarioSet
from frarl.car_following.scenarios.random import random_scenarios
from frarl.car_following.scenarios.synthetic import PAPER_SIZE, naturalistic_split
from frarl.car_following.training.config import CarFollowingEnvConfig
from mtlfalsify.errors import ConfigError

SCENARIO_SETS = ("train", "test", "random")
#: Offset between the dataset seed and the random-scenario seed, so the two never coincide.
RANDOM_SEED_OFFSET = 7919


def dataset_split(cfg: CarFollowingEnvConfig, split: str) -> ScenarioSet:
    """The ``train`` or ``test`` split of the configured dataset."""
    if cfg.scenarios == "highd":
        from frarl.car_following.scenarios import highd

        return highd.highd_split(cfg.highd_path, split, seed=cfg.data_seed)
    return naturalistic_split(split, n=cfg.n_trajectories or PAPER_SIZE, seed=cfg.data_seed)


def scenario_set(cfg: CarFollowingEnvConfig, name: str) -> ScenarioSet:
    """Scenario set ``name`` (``train``, ``test`` or ``random``) of a run's environment.

    Raises:
        ConfigError: On an unknown set name.
    """
    if name not in SCENARIO_SETS:
        raise ConfigError(f"unknown scenario set '{name}' (known: {', '.join(SCENARIO_SETS)})")
    if name == "random":
        n = len(dataset_split(cfg, "test"))
        scenarios = random_scenarios(n, seed=cfg.data_seed + RANDOM_SEED_OFFSET)
    else:
        scenarios = dataset_split(cfg, name)
    return scenarios if name == "train" else with_fixed_gaps(scenarios, cfg.data_seed)


def with_fixed_gaps(scenarios: ScenarioSet, seed: int) -> ScenarioSet:
    """Resolve "sample at reset" gaps (NaN) once with ``seed``, as the env would at reset.

    Evaluation sets get fixed initial gaps so that every policy, seed and method meets exactly
    the same situations (the env samples ``s_safe + U[0, 40]`` per reset otherwise).
    """
    gap = place_leader(
        scenarios.gap0,
        scenarios.v_ego0,
        scenarios.v_lead0,
        DEFAULT_PARAMS,
        np.random.default_rng(seed),
    )
    return ScenarioSet(
        scenarios.lead_accel,
        scenarios.v_lead0,
        gap,
        scenarios.v_ego0,
        meta=scenarios.meta,
        name=scenarios.name,
    )


def fixed_subset(scenarios: ScenarioSet, n: int | None, seed: int) -> ScenarioSet:
    """``n`` scenarios drawn without replacement with ``seed`` (all of them if n is None or >= N).

    Rows keep their original order, so a subset of a memory-mapped set reads sequentially.
    """
    if n is None or n >= len(scenarios):
        return scenarios
    rows = np.sort(np.random.default_rng(seed).choice(len(scenarios), size=n, replace=False))
    return scenarios[rows]
