"""Issue 26 item 2's "no win by timidity": the speed ratio and gaps of a recorded rollout.

Hand-computed cases from the definition (the driven steps 1..steps_i of each episode),
policies whose ratio is known (one that stops, one that copies the
leader's acceleration), the errors, and the study CLI on committed policies.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from frarl.car_following.envs.dynamics import CarFollowingParams
from frarl.car_following.envs.rollout import RolloutResult, rollout
from frarl.car_following.evaluation.keeping_up import keeping_up
from frarl.car_following.scenarios import random_scenarios
from mtlfalsify import Trace
from mtlfalsify.errors import ConfigError
from studies import keeping_up as study


def _recorded(steps, v_ego, v_lead, gap, s_safe) -> RolloutResult:
    """A RolloutResult of hand-made (N, T) traces."""
    n, t = np.shape(v_ego)
    trace = Trace(
        np.arange(t, dtype=float),
        {"v_ego": v_ego, "v_lead": v_lead, "gap": gap, "s_safe": s_safe},
    )
    zeros = np.zeros(n)
    return RolloutResult(
        returns=zeros,
        outcomes=np.zeros(n, np.int8),
        steps=np.asarray(steps, np.int64),
        safe_distance_violations=np.zeros(n, np.int64),
        collided=np.zeros(n, bool),
        reversed=np.zeros(n, bool),
        gap0=zeros,
        trace=trace,
    )


def test_the_ratio_and_gaps_are_over_the_driven_steps_only():
    # episode 0 drives steps 1..2, episode 1 steps 1..3; sample 0 and later samples not read
    v_ego = [[99.0, 10.0, 20.0, 99.0], [99.0, 5.0, 5.0, 5.0]]
    v_lead = [[99.0, 20.0, 20.0, 99.0], [99.0, 10.0, 10.0, 10.0]]
    gap = [[99.0, 30.0, 40.0, 99.0], [99.0, 10.0, 20.0, 50.0]]
    s_safe = [[0.0, 10.0, 10.0, 0.0], [0.0, 5.0, 5.0, 5.0]]
    measured = keeping_up(_recorded([2, 3], v_ego, v_lead, gap, s_safe))
    assert measured.steps == 5
    assert measured.speed_ratio == pytest.approx((10 + 20 + 15) / (40 + 30))
    assert measured.ego_speed == pytest.approx(45 / 5)
    assert measured.lead_speed == pytest.approx(70 / 5)
    assert measured.gap_median == 30.0  # of 30, 40, 10, 20, 50
    assert measured.gap_p10 == pytest.approx(np.quantile([30, 40, 10, 20, 50], 0.1))
    assert measured.gap_p90 == pytest.approx(np.quantile([30, 40, 10, 20, 50], 0.9))
    assert measured.margin_median == 20.0  # of 20, 30, 5, 15, 45


def test_a_policy_that_stops_is_timid_and_one_that_copies_the_leader_keeps_up():
    params = CarFollowingParams(standstill="hold")
    scenarios = random_scenarios(40, seed=5, accel_range=(0.0, 0.0))  # leaders at constant speed
    stop = keeping_up(
        rollout(
            "ba", lambda o: -np.ones((len(o), 1), np.float32), scenarios, record=True, params=params
        )
    )
    assert stop.speed_ratio < 0.3
    steady = keeping_up(
        rollout(
            "ba", lambda o: np.zeros((len(o), 1), np.float32), scenarios, record=True, params=params
        )
    )
    assert steady.speed_ratio == pytest.approx(1.0)  # (the ego starts at the leader's speed)
    assert stop.gap_median > steady.gap_median


def test_bad_rollouts_are_config_errors():
    result = rollout("ba", lambda o: np.zeros((len(o), 1), np.float32), random_scenarios(3, 0))
    with pytest.raises(ConfigError, match="recorded"):
        keeping_up(result)
    with pytest.raises(ConfigError, match="no driven step"):
        keeping_up(_recorded([0], [[1.0, 1.0]], [[1.0, 1.0]], [[5.0, 5.0]], [[1.0, 1.0]]))
    still = _recorded([1], [[0.0, 1.0]], [[0.0, 0.0]], [[5.0, 5.0]], [[1.0, 1.0]])
    with pytest.raises(ConfigError, match="never moved"):
        keeping_up(still)


def test_the_study_measures_committed_policies(tmp_path):
    argv = ["--runs", "results/study/runs", "--labels", "ppo", "--systems", "ba", "--n", "40"]
    assert study.main([*argv, "--out", str(tmp_path)]) == 0
    per_run = pd.read_csv(tmp_path / "per_run.csv")
    assert sorted(per_run["seed"].unique()) == list(range(6))
    assert set(per_run["scenarios"]) == {"test", "random"}
    assert (per_run["n"] == 40).all()
    assert per_run["speed_ratio"].between(0.0, 2.0).all()
    table = (tmp_path / "tables.md").read_text()
    assert "| ba | ppo | test | 6 |" in table
    with pytest.raises(SystemExit) as raised:
        study.main([*argv, "--sets", "train", "--out", str(tmp_path)])
    assert raised.value.code == 2
