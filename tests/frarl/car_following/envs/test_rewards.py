from __future__ import annotations

import math

import numpy as np
import pytest

from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.dynamics import CarFollowingParams
from frarl.car_following.envs.rewards import (
    acc_reward,
    action_rate_term,
    ba_reward,
    keep_up_term,
    step_reward,
)
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.scenarios import random_scenarios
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
    for other in ("pendulum", "lka", ""):  # no system of the client's: an error, not ACC
        with pytest.raises(UnknownNameError, match="system"):
            step_reward(other, *args)


def test_action_rate_term_hand_computed():
    before, after = np.array([-10.0, 0.0, 3.0]), np.array([10.0, -10.0, 3.0])
    # full swing: -w; coasting -> full braking: -w/4; no change: 0
    term = action_rate_term(before, after, (-10.0, 10.0), 0.2)
    np.testing.assert_allclose(term, [-0.2, -0.05, 0.0])
    assert (action_rate_term(before, after, (-10.0, 10.0), 0.0) == 0.0).all()


def _env_episode(weight, params, actions):
    env = CarFollowingEnv("acc", random_scenarios(2, seed=3), params, action_rate_weight=weight)
    env.reset(seed=1)
    rewards = []
    for action in actions:
        _, reward, terminated, truncated, _ = env.step(action[None])
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(rewards), np.diff(env.episode_trace()["a_ego"])


def _vec_episode(weight, params, actions):
    venv = CarFollowingVecEnv(
        2, "acc", random_scenarios(4, seed=3), seed=0, params=params, action_rate_weight=weight
    )
    a = [venv.reset()[:, 4] * 10.0]  # a_ego / 10 m/s^2 is the fifth feature
    rewards = []
    for action in actions:
        _, reward, dones, _ = venv.step(np.array([[action], [-action]]))
        if dones.any():  # the simulator now holds the next episode's start
            break
        rewards.append(reward)
        a.append(venv.simulator.a_ego.copy())
    return np.array(rewards, dtype=np.float64), np.diff(np.array(a), axis=0)


@pytest.mark.parametrize("standstill", ["reverse", "hold"])
@pytest.mark.parametrize("episode", [_env_episode, _vec_episode])
def test_action_rate_term_is_added_for_the_recorded_acceleration_change(standstill, episode):
    params = CarFollowingParams(standstill=standstill)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, 150).astype(np.float32)
    plain, change = episode(0.0, params, actions)
    smooth, _ = episode(0.3, params, actions)
    assert plain.shape == smooth.shape
    assert len(plain) > 10
    atol = 1e-6 if episode is _vec_episode else 1e-12  # the VecEnv's rewards are float32
    np.testing.assert_allclose(smooth - plain, -0.3 * (change / 20.0) ** 2, rtol=0, atol=atol)
    assert (smooth < plain).any()


def test_keep_up_term_pays_exactly_on_eq14_zero_case():
    # failed; too close; slower than the leader; as fast; faster; both stopped
    failed = np.array([True, False, False, False, False, False])
    gap = np.array([50.0, 5.0, 50.0, 50.0, 50.0, 10.0])
    s_safe = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 0.0])
    v_ego = np.array([20.0, 20.0, 19.99, 20.0, 21.0, 0.0])
    v_lead = np.array([20.0, 20.0, 20.0, 20.0, 20.0, 0.0])
    term = keep_up_term(failed, gap, s_safe, v_ego, v_lead, 0.01)
    np.testing.assert_array_equal(term, [0.0, 0.0, 0.0, 0.01, 0.01, 0.01])
    np.testing.assert_array_equal(term > 0, acc_reward(failed, gap, s_safe, v_ego, v_lead) == 0)
    assert (keep_up_term(failed, gap, s_safe, v_ego, v_lead, 0.0) == 0.0).all()


def _keep_up_rewards(bonus, standstill):
    """Rewards of one VecEnv episode with and without the bonus, and the states after each step."""
    params = CarFollowingParams(standstill=standstill)
    venv = CarFollowingVecEnv(
        2, "acc", random_scenarios(4, seed=5), seed=0, params=params, keep_up_bonus=bonus
    )
    venv.reset()
    actions = np.random.default_rng(1).uniform(-0.3, 1.0, 120)
    rewards, states = [], []
    for action in actions:
        _, reward, dones, _ = venv.step(np.array([[action], [-action]]))
        if dones.any():
            break
        sim = venv.simulator
        rewards.append(reward)
        states.append((sim.gap.copy(), sim.s_safe.copy(), sim.v_ego.copy(), sim.v_lead.copy()))
    return np.array(rewards, dtype=np.float64), states


@pytest.mark.parametrize("standstill", ["reverse", "hold"])
def test_keep_up_bonus_is_added_on_the_steps_eq14_rewards_with_zero(standstill):
    plain, states = _keep_up_rewards(0.0, standstill)
    bonus, _ = _keep_up_rewards(0.02, standstill)
    assert plain.shape == bonus.shape
    assert len(plain) > 10
    expected = np.array([np.where((g >= s) & (ve >= vl), 0.02, 0.0) for g, s, ve, vl in states])
    np.testing.assert_allclose(bonus - plain, expected, rtol=0, atol=1e-6)  # float32 rewards
    assert (expected > 0).any()
    assert (expected == 0).any()
