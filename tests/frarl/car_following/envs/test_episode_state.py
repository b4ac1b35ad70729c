"""CarFollowingVecEnv.episode_state / restore_episode_state: episodes continue exactly."""

from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.scenarios import random_scenarios


def _steps(env, actions):
    out = []
    for a in actions:
        env.step_async(a)
        obs, rewards, dones, _ = env.step_wait()
        out.append((obs.copy(), rewards.copy(), dones.copy()))
    return out


def test_a_restored_env_continues_every_episode_step_for_step():
    scenarios = random_scenarios(16, seed=1)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(600, 4, 1)).astype(np.float32)
    a = CarFollowingVecEnv(4, "acc", scenarios, seed=3)
    a.reset()
    _steps(a, actions[:250])  # mid-episode for every env
    state, rng = a.episode_state(), a.rng.bit_generator.state
    b = CarFollowingVecEnv(4, "acc", scenarios, seed=99)
    b.reset()
    b.restore_episode_state(state)
    b.rng.bit_generator.state = rng
    expected, got = _steps(a, actions[250:]), _steps(b, actions[250:])  # past episode ends
    assert any(d.any() for _, _, d in expected)
    for (oa, ra, da), (ob, rb, db) in zip(expected, got, strict=True):
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)


def test_a_state_of_another_size_is_refused():
    state = CarFollowingVecEnv(4, "ba", random_scenarios(8, seed=0), seed=0).episode_state()
    other = CarFollowingVecEnv(3, "ba", random_scenarios(8, seed=0), seed=0)
    with pytest.raises(ValueError, match="does not fit"):
        other.restore_episode_state(state)
    del state["t"]
    same = CarFollowingVecEnv(4, "ba", random_scenarios(8, seed=0), seed=0)
    with pytest.raises(ValueError, match="'t'"):
        same.restore_episode_state(state)
