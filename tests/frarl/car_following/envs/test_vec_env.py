from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.dynamics import OBSERVATION_SCALE, safe_distance
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.scenarios import MixtureSource, ScenarioSet, random_scenarios


def test_auto_reset_on_collision_follows_sb3_conventions(constant_scenarios):
    scen = constant_scenarios(30.0, 15.0, accel=-8.0)
    venv = CarFollowingVecEnv(3, "ba", scen, seed=0)
    venv.reset()
    for _ in range(500):
        obs, rewards, dones, infos = venv.step(np.zeros((3, 1), np.float32))
        if dones.any():
            break
    assert dones.all()  # identical scenarios end together
    for i in range(3):
        assert infos[i]["outcome"] == "collision"
        assert infos[i]["TimeLimit.truncated"] is False
        assert infos[i]["terminal_observation"][0] <= 0.0  # gap <= 0 at the end
        assert rewards[i] == -1.0
    # the returned observation is the first of the new episode: gap 15 m, equal speeds
    np.testing.assert_allclose(obs[0], np.array([15.0, 0, 30.0, 0, 0]) / OBSERVATION_SCALE)


def test_truncation_is_flagged(constant_scenarios):
    venv = CarFollowingVecEnv(2, "acc", constant_scenarios(5.0, 20.0), seed=0)
    venv.reset()
    for step in range(1, 501):  # noqa: B007 (the step count is checked after the loop)
        _, _, dones, infos = venv.step(np.zeros((2, 1), np.float32))
        if dones.any():
            break
    assert step == 500
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["outcome"] == "time_limit"


def test_matches_the_single_env_step_for_step(feedback_policy):
    scen = random_scenarios(1, seed=5)
    scen = ScenarioSet(scen.lead_accel, scen.v_lead0, [20.0])
    venv = CarFollowingVecEnv(1, "acc", scen, seed=0)
    env = CarFollowingEnv("acc", scen)
    obs_v = venv.reset()
    obs_e, _ = env.reset(seed=0)
    for _ in range(500):
        action = feedback_policy(obs_v)
        obs_v, r_v, done_v, info_v = venv.step(action)
        obs_e, r_e, term, trunc, _ = env.step(action[0])
        assert r_v[0] == pytest.approx(r_e, abs=1e-6)
        if term or trunc:
            np.testing.assert_array_equal(info_v[0]["terminal_observation"], obs_e)
            break
        np.testing.assert_array_equal(obs_v[0], obs_e)
    assert done_v[0]


def test_sampled_gaps_respect_the_start_rule_and_seed():
    scen = random_scenarios(50, seed=1)
    a = CarFollowingVecEnv(64, "ba", scen, seed=7).reset()
    b = CarFollowingVecEnv(64, "ba", scen, seed=7).reset()
    np.testing.assert_array_equal(a, b)
    gap, v_ego, v_rel = a[:, 0] * 50.0, a[:, 2] * 30.0, a[:, 1] * 10.0
    floor = np.maximum(safe_distance(v_ego, v_ego - v_rel), 1.0)
    assert np.all(gap >= floor - 1e-4)
    assert np.all(gap <= floor + 40.0 + 1e-4)


def test_scenario_source_can_be_switched_and_mixed(constant_scenarios):
    venv = CarFollowingVecEnv(4, "ba", constant_scenarios(20.0, 30.0), seed=0)
    venv.reset()
    pool = constant_scenarios(25.0, 44.0)
    venv.set_scenario_source(MixtureSource([pool], [1.0]))
    obs = venv.reset()
    np.testing.assert_allclose(obs[:, 0], 44.0 / 50.0)
    venv.env_method("set_scenario_source", constant_scenarios(20.0, 30.0))
    np.testing.assert_allclose(venv.reset()[:, 0], 30.0 / 50.0)
    assert venv.get_attr("system") == ["ba"] * 4
    assert venv.env_is_wrapped(object) == [False] * 4


def test_ppo_runs_on_it(tmp_path):
    venv = VecMonitor(CarFollowingVecEnv(4, "ba", random_scenarios(10, seed=0), seed=0))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64


def test_seed_method_reseeds_the_next_reset():
    scen = random_scenarios(30, seed=2)
    venv = CarFollowingVecEnv(8, "acc", scen, seed=123)
    assert venv.seed(5) == [5 + i for i in range(8)]
    np.testing.assert_array_equal(venv.reset(), CarFollowingVecEnv(8, "acc", scen, seed=5).reset())
    assert isinstance(venv.rng, np.random.Generator)
    assert venv.simulator.n == 8
