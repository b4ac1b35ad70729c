from __future__ import annotations

import math

import numpy as np
import pytest

from frarl.envs.rewards import acc_reward, ba_reward, step_reward
from mtlfalsify.errors import UnknownNameError


def acc(failed, gap, s_safe, v_ego, v_lead):
    a = [np.array([x]) for x in (gap, s_safe, v_ego, v_lead)]
    return float(acc_reward(np.array([failed]), *a)[0])


def test_ba_reward_eq13():
    np.testing.assert_array_equal(ba_reward(np.array([True, False])), [-1.0, 0.0])


def test_acc_failure_is_minus_one_whatever_else_holds():
    assert acc(True, -0.5, 10.0, 5.0, 20.0) == -1.0


def test_acc_inside_safe_distance():
    # s = 5 < s_safe = 10: -0.1 exp(-5 * 0.5)
    assert acc(False, 5.0, 10.0, 25.0, 20.0) == pytest.approx(-0.1 * math.exp(-2.5))
    # both s < s_safe and v_ego < v_lead: the cases are tried in order, the distance term wins
    assert acc(False, 5.0, 10.0, 10.0, 20.0) == pytest.approx(-0.1 * math.exp(-2.5))


def test_acc_slower_than_leader_beyond_safe_distance():
    # s >= s_safe and v_ego = 10 < v_lead = 20: -0.05 exp(-5 * 0.5)
    assert acc(False, 30.0, 10.0, 10.0, 20.0) == pytest.approx(-0.05 * math.exp(-2.5))
    # exactly at the safe distance counts as "not closer"
    assert acc(False, 10.0, 10.0, 10.0, 20.0) == pytest.approx(-0.05 * math.exp(-2.5))


def test_acc_zero_otherwise_and_no_warnings_at_extremes():
    assert acc(False, 30.0, 10.0, 20.0, 20.0) == 0.0
    # huge negative v_ego / gap in unused branches must not overflow (warnings are errors)
    r = acc_reward(
        np.array([True, False]), np.array([-1e6, 1e6]), np.array([0.0, 0.0]),
        np.array([-1e6, 0.0]), np.array([0.0, 0.0]),
    )  # fmt: skip
    np.testing.assert_array_equal(r, [-1.0, 0.0])


def test_step_reward_dispatch_and_unknown_system():
    args = (
        np.array([False]),
        np.array([5.0]),
        np.array([10.0]),
        np.array([25.0]),
        np.array([20.0]),
    )
    assert step_reward("BA", *args)[0] == 0.0
    assert step_reward("acc", *args)[0] < 0.0
    with pytest.raises(UnknownNameError, match="did you mean 'acc'"):
        step_reward("acx", *args)
