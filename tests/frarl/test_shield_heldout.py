"""Held-out scenario families are solvable, and the shield makes any policy safe on them."""

from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.envs.dynamics import (
    OBSERVATION_SCALE,
    CarFollowingParams,
    Outcome,
    action_to_accel,
    start_gap_floor,
)
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.scenarios.heldout import FAMILIES, heldout_families, heldout_family
from frarl.car_following.scenarios.random import random_scenarios
from frarl.car_following.shield import shielded
from mtlfalsify.errors import ConfigError

HOLD = CarFollowingParams(standstill="hold")


def full_brake(obs):
    return -np.ones((len(obs), 1), dtype=np.float32)


def full_throttle(obs):
    return np.ones((len(obs), 1), dtype=np.float32)


def chatter(obs):
    # the failure mode of the study's FRARL policies: +-1 alternating at standstill
    return np.where(np.arange(len(obs))[:, None] % 2 == 0, 1.0, -1.0).astype(np.float32)


@pytest.fixture(scope="module")
def families():
    return heldout_families(80, seed=3)


def test_families_are_physically_solvable(families):
    # braking at a_max at once never fails when the brakes hold at standstill: no family asks
    # the impossible (leader within a_max, start no closer than eq. 12)
    for name, scenarios in families.items():
        assert scenarios.lead_accel.min() >= -10.0, name
        floor = start_gap_floor(scenarios.v_ego0, scenarios.v_lead0, HOLD)
        assert np.all(scenarios.gap0 >= floor - 1e-12), name
        result = rollout("ba", full_brake, scenarios, params=HOLD)
        assert not np.isin(result.outcomes, [Outcome.COLLISION, Outcome.REVERSE]).any(), name


def test_families_are_seeded_and_distinct():
    a = heldout_family("cut_in", 5, seed=1)
    b = heldout_family("cut_in", 5, seed=1)
    c = heldout_family("cut_in", 5, seed=2)
    assert np.array_equal(a.lead_accel, b.lead_accel)
    assert not np.array_equal(a.v_lead0, c.v_lead0)
    assert set(FAMILIES) == {"emergency_stop", "stop_and_go", "cut_in", "brake_pulses"}


def test_unknown_family_and_empty_set_are_config_errors():
    with pytest.raises(ConfigError, match="unknown held-out family"):
        heldout_family("tailgate", 3)
    with pytest.raises(ConfigError, match="n >= 1"):
        heldout_family("cut_in", 0)


@pytest.mark.parametrize("policy", [full_throttle, chatter], ids=["throttle", "chatter"])
@pytest.mark.parametrize("standstill", ["reverse", "hold"])
def test_shield_keeps_reckless_policies_safe(families, policy, standstill):
    params = CarFollowingParams(standstill=standstill)
    sets = [*families.values(), random_scenarios(150, seed=4)]
    for scenarios in sets:
        unguarded = rollout("ba", policy, scenarios, params=params)
        guarded = rollout("ba", shielded(policy, params=params), scenarios, params=params)
        failed = np.isin(guarded.outcomes, [Outcome.COLLISION, Outcome.REVERSE])
        assert not failed.any(), scenarios.name
        if policy is full_throttle:  # the test has teeth: unguarded, the policy crashes
            assert (unguarded.outcomes == Outcome.COLLISION).any(), scenarios.name


def test_shield_leaves_safe_actions_alone():
    # far from the leader at equal speed, a mild action passes through unchanged
    obs = np.array([[100.0 / 50, 0.0, 20.0 / 30, 0.0, 0.0]], dtype=np.float32)
    action = shielded(lambda o: np.full((len(o), 1), 0.25, dtype=np.float32))(obs)
    assert action[0, 0] == pytest.approx(0.25)
    # inside the safe distance it brakes fully
    close = np.array([[2.0 / 50, 0.0, 20.0 / 30, 0.0, 0.0]], dtype=np.float32)
    assert shielded(full_throttle)(close)[0, 0] == -1.0


def test_heldout_study_takes_only_finished_runs(tmp_path):
    from studies.heldout import run_folders

    for name, files in {"done": ("config.yaml", "model.zip"), "training": ("config.yaml",)}.items():
        run = tmp_path / f"ba_{name}" / "seed_0"
        run.mkdir(parents=True)
        for file in files:
            (run / file).write_text("x")
    assert run_folders(tmp_path) == [tmp_path / "ba_done" / "seed_0"]


def test_shield_never_reverses_a_car_its_float32_observation_rounds_up():
    # true speeds around one full-brake step (a_max dt = 0.4 m/s) and near standstill, observed
    # as the env observes them (float32, then divided by the scale in float32): the true speed
    # may be below the observed one, and the shield's action must not take it below 0
    params = CarFollowingParams()
    bounds = params.ego_accel_bounds
    v_true = np.concatenate([0.4 + np.linspace(-1e-6, 1e-6, 2001), np.geomspace(1e-9, 1.0, 2001)])
    features = np.zeros((len(v_true), 5), dtype=np.float32)
    features[:, 0] = 0.1  # 10 cm behind a leader at the same speed: the distance rule brakes
    features[:, 2] = v_true
    obs = features / OBSERVATION_SCALE
    action = shielded(full_throttle, params=params)(obs)
    accel = action_to_accel(action.astype(np.float64).reshape(-1), bounds)
    assert (v_true + accel * params.dt >= 0.0).all()
    # the test can fail: testing the rule on the observed speed reverses some of these cars
    v_obs = obs[:, 2].astype(np.float64) * 30.0
    assert (v_true + bounds[0] * params.dt < 0.0)[v_obs + bounds[0] * params.dt >= 0.0].any()
