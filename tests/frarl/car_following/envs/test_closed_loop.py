from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.envs.closed_loop import ClosedLoopSystem, default_search_space
from frarl.car_following.envs.dynamics import safe_distance
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.scenarios import adversarial_scenarios
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.system import System

TIMES = np.arange(501) * 0.04


def coast(obs):
    return np.zeros((len(obs), 1), np.float32)


def test_is_an_mtlfalsify_system_with_batched_traces():
    sys = ClosedLoopSystem("ba", coast)
    assert isinstance(sys, System)
    a = np.zeros((3, 501))
    a[0, 25:] = -8.0  # the first leader brakes hard: the coasting ego crashes
    trace = sys.simulate(
        {"gap0": np.full(3, 20.0), "v_lead0": np.full(3, 25.0)}, {"a_lead": a}, TIMES
    )
    assert trace.batch_size == 3
    assert len(trace) == 501
    assert set(trace.names) >= {"gap", "v_ego", "v_lead", "a_ego", "a_lead", "s_safe"}
    gap = trace["gap"][0]
    hit = int(np.argmax(gap <= 0))
    assert hit > 0
    # after the collision every signal holds its terminal value
    for name in trace.names:
        assert np.all(trace[name][0, hit:] == trace[name][0, hit])
    assert np.all(trace["gap"][1:] > 0)


def test_inputs_apply_over_the_following_step():
    a = np.zeros((1, 5))
    a[0, 0] = 1.0  # applied over [0, 0.04)
    tr = ClosedLoopSystem("ba", coast).simulate(
        {"gap0": [30.0], "v_lead0": [20.0]}, {"a_lead": a}, TIMES[:5]
    )
    assert tr["v_lead"][0].tolist() == pytest.approx([20.0, 20.04, 20.04, 20.04, 20.04])
    assert tr["a_lead"][0].tolist() == pytest.approx([0.0, 1.0, 0.0, 0.0, 0.0])


def test_gap_offset_and_start_rule():
    sys = ClosedLoopSystem("acc", coast)
    v = np.array([20.0, 30.0])
    a = np.zeros((2, 3))
    tr = sys.simulate({"gap_offset": np.array([0.0, 5.0]), "v_lead0": v}, {"a_lead": a}, TIMES[:3])
    np.testing.assert_allclose(tr["gap"][:, 0], safe_distance(v, v) + np.array([0.0, 5.0]))
    tr = sys.simulate({"gap0": np.array([0.0, 1e3]), "v_lead0": v}, {"a_lead": a}, TIMES[:3])
    np.testing.assert_allclose(tr["gap"][:, 0], [6.0, 1e3])


@pytest.mark.parametrize(
    ("x0", "inputs", "times", "match"),
    [
        ({"gap0": [1.0]}, {"a_lead": np.zeros((1, 3))}, TIMES[:3], "v_lead0"),
        ({"v_lead0": [1.0]}, {"a_lead": np.zeros((1, 3))}, TIMES[:3], "gap"),
        ({"gap0": [1.0], "v_lead0": [1.0]}, {"u": np.zeros((1, 3))}, TIMES[:3], "a_lead"),
        ({"gap0": [1.0], "v_lead0": [1.0]}, {"a_lead": np.zeros((1, 3))}, TIMES[:3] * 2, "dt"),
        ({"gap0": [1.0], "v_lead0": [1.0]}, {"a_lead": np.zeros((1, 4))}, TIMES[:3], "shape"),
        ({"gap0": [1.0, 2.0], "v_lead0": [1.0]}, {"a_lead": np.zeros((1, 3))}, TIMES[:3], "shape"),
    ],
)
def test_bad_calls_are_config_errors(x0, inputs, times, match):
    with pytest.raises(ConfigError, match=match):
        ClosedLoopSystem("ba", coast).simulate(x0, inputs, times)


def test_agrees_with_rollout_of_the_same_adversarial_scenarios(feedback_policy):
    rng = np.random.default_rng(0)
    gap0, v0 = rng.uniform(5, 40, 8), rng.uniform(10, 35, 8)
    a = rng.uniform(-6, 4, (8, 501))
    result = ClosedLoopSystem("acc", feedback_policy).run(
        {"gap0": gap0, "v_lead0": v0}, {"a_lead": a}, TIMES
    )
    reference = rollout("acc", feedback_policy, adversarial_scenarios(gap0, v0, a[:, :500]))
    np.testing.assert_array_equal(result.returns, reference.returns)
    np.testing.assert_array_equal(result.outcomes, reference.outcomes)
    np.testing.assert_array_equal(
        result.safe_distance_violations, reference.safe_distance_violations
    )


def test_default_search_space_round_trip():
    space = default_search_space("ba")
    x0, inputs = space.decode(np.random.default_rng(1).random((4, space.dim)))
    tr = ClosedLoopSystem("ba", coast).simulate(x0, inputs, space.times)
    assert tr["gap"].shape == (4, 501)
    assert np.all(np.abs(inputs["a_lead"]) <= 10.0)


def test_compaction_changes_nothing(monkeypatch, feedback_policy):
    import frarl.car_following.envs.rollout as rollout_module
    from frarl.car_following.scenarios import random_scenarios

    scen = random_scenarios(60, seed=9, accel_range=(-8.0, 4.0))

    def wild(obs):  # mixes early crashes, reversing and long episodes
        return np.where(obs[:, :1] > 0.5, 1.0, feedback_policy(obs))

    compacted = rollout("acc", wild, scen, record=True)
    assert len(set(compacted.steps.tolist())) > 5  # episodes end at many different steps
    monkeypatch.setattr(rollout_module, "COMPACT_SHARE", 0.0)
    plain = rollout("acc", wild, scen, record=True)
    for field in ("returns", "outcomes", "steps", "safe_distance_violations", "collided"):
        np.testing.assert_array_equal(getattr(compacted, field), getattr(plain, field))
    for name in plain.trace.names:
        np.testing.assert_array_equal(compacted.trace[name], plain.trace[name])
