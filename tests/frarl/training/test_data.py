"""Scenario sets of a run: splits, the random set, fixed subsets and fixed initial gaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from frarl.car_following.envs.dynamics import safe_distance
from frarl.car_following.training.config import CarFollowingEnvConfig as EnvConfig
from frarl.car_following.training.data import fixed_subset, scenario_set
from mtlfalsify.errors import ConfigError

HIGHD = Path(__file__).parents[1] / "data" / "highd"


def test_synthetic_splits_random_set_and_fixed_gaps():
    cfg = EnvConfig(n_trajectories=500)
    train, test, rand = (scenario_set(cfg, name) for name in ("train", "test", "random"))
    assert (len(train), len(test), len(rand)) == (350, 150, 150)
    assert np.isnan(train.gap0).all()  # the env samples training gaps at reset
    for s in (test, rand):
        floor = np.maximum(safe_distance(s.v_ego0, s.v_lead0), 1.0)
        assert ((s.gap0 >= floor - 1e-9) & (s.gap0 <= floor + 40 + 1e-9)).all()
    # evaluation sets are the same every time they are built (comparable across runs)
    np.testing.assert_array_equal(scenario_set(cfg, "test").gap0, test.gap0)
    np.testing.assert_array_equal(scenario_set(cfg, "random").lead_accel, rand.lead_accel)
    with pytest.raises(ConfigError, match="unknown scenario set 'tset'"):
        scenario_set(cfg, "tset")


def test_highd_folder_is_a_scenario_source():
    cfg = EnvConfig(scenarios="highd", highd_path=str(HIGHD))
    train, test = scenario_set(cfg, "train"), scenario_set(cfg, "test")
    assert len(train) > 0
    assert len(test) > 0
    assert len(scenario_set(cfg, "random")) == len(test)


def test_fixed_subset_is_deterministic_and_ordered():
    test = scenario_set(EnvConfig(n_trajectories=500), "test")
    a, b = fixed_subset(test, 40, seed=3), fixed_subset(test, 40, seed=3)
    np.testing.assert_array_equal(a.gap0, b.gap0)
    assert len(a) == 40
    assert len(set(a.gap0.tolist())) == 40  # without replacement
    assert fixed_subset(test, None, 0) is test
    assert fixed_subset(test, 10**6, 0) is test
    assert not np.array_equal(fixed_subset(test, 40, seed=4).gap0, a.gap0)
