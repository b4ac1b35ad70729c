from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import frarl
from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.scenarios import ScenarioSet, random_scenarios
from mtlfalsify.cli import main as mtl_main
from mtlfalsify.csv_io import write_trace
from mtlfalsify.errors import ConfigError
from mtlfalsify.resources import SPECS_DIR


@pytest.fixture(scope="module")
def small():
    return random_scenarios(20, seed=0)


@pytest.mark.parametrize("env_id", sorted(frarl.ENV_IDS))
def test_registered_envs_pass_both_checkers(env_id, small):
    env = gym.make(env_id, scenarios=small)
    assert env.spec.max_episode_steps == 500
    gym_check_env(env.unwrapped)
    sb3_check_env(env)
    assert env.unwrapped.system == frarl.ENV_IDS[env_id]


def test_module_prefixed_id_imports_frarl_first(small):
    env = gym.make("frarl:frarl/ACC-v0", scenarios=small)
    assert env.unwrapped.system == "acc"


def test_spaces_are_float32_and_normalised(small):
    env = CarFollowingEnv("ba", small)
    assert env.action_space.dtype == np.float32
    assert env.observation_space.dtype == np.float32
    assert env.action_space.low.tolist() == [-1.0]
    assert env.action_space.high.tolist() == [1.0]


def test_seeded_reset_is_deterministic(small):
    def episode(seed):
        env = gym.make("frarl/ACC-v0", scenarios=small)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(30):
            obs, *_ = env.step(np.array([0.3], np.float32))
            out.append(obs)
        return np.array(out)

    np.testing.assert_array_equal(episode(3), episode(3))
    assert not np.array_equal(episode(3), episode(4))


def test_collision_terminates_with_minus_one(constant_scenarios):
    # leader brakes at 8 m/s^2 from 30 m/s, the ego keeps full speed
    scen = constant_scenarios(30.0, 15.0, accel=-8.0)
    env = gym.make("frarl/BA-v0", scenarios=scen)
    env.reset(seed=0)
    rewards = []
    while True:
        _, r, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        rewards.append(r)
        if terminated or truncated:
            break
    assert terminated
    assert not truncated
    assert info["outcome"] == "collision"
    assert info["gap"] <= 0
    assert rewards[-1] == -1.0
    assert set(rewards[:-1]) == {0.0}


def test_reverse_terminates(constant_scenarios):
    env = CarFollowingEnv("ba", constant_scenarios(0.2, 30.0))  # 0.2 - 10 * 0.04 < 0
    env.reset(seed=0)
    _, r, terminated, truncated, info = env.step(np.array([-1.0], np.float32))
    assert terminated
    assert not truncated
    assert info["outcome"] == "reverse"
    assert r == -1.0


def test_lane_end_truncates_and_time_limit_comes_from_the_wrapper(constant_scenarios):
    env = gym.make("frarl/BA-v0", scenarios=constant_scenarios(40.0, 20.0))  # 40 m/s, 20 s
    env.reset(seed=0)
    for step in range(1, 501):  # noqa: B007 (the step count is checked after the loop)
        *_, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        if terminated or truncated:
            break
    # the leader's rear bumper starts at 30 m and needs 570 / 40 = 14.25 s
    assert truncated
    assert not terminated
    assert info["outcome"] == "lane_end"
    assert step == 357
    env = gym.make("frarl/BA-v0", scenarios=constant_scenarios(5.0, 20.0))
    env.reset(seed=0)
    for step in range(1, 501):  # noqa: B007 (the step count is checked after the loop)
        *_, terminated, truncated, info = env.step(np.array([0.0], np.float32))
        if terminated or truncated:
            break
    assert step == 500
    assert truncated
    assert not terminated


def test_leader_placed_beyond_the_lane_end_still_takes_one_step(constant_scenarios):
    # a reset state is never terminal: env and batched rollout both take one step
    scen = constant_scenarios(20.0, 700.0)
    env = CarFollowingEnv("ba", scen)
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(np.array([0.0], np.float32))
    assert truncated
    assert not terminated
    assert info["outcome"] == "lane_end"
    result = rollout("ba", lambda o: np.zeros((len(o), 1)), scen)
    assert result.steps.tolist() == [1]
    assert result.outcome_names() == ["lane_end"]


def test_reset_option_plays_a_given_scenario(small, constant_scenarios):
    env = CarFollowingEnv("acc", small)
    _, info = env.reset(seed=0, options={"scenario": constant_scenarios(20.0, 33.0)[0]})
    assert info["gap"] == 33.0
    with pytest.raises(ConfigError):
        env.reset(options={"scenario": small})


def test_single_env_agrees_with_the_batched_rollout(feedback_policy):
    scen = random_scenarios(6, seed=2)
    scen = ScenarioSet(scen.lead_accel, scen.v_lead0, np.linspace(10, 40, 6), name="fixed")
    batched = rollout("acc", feedback_policy, scen, record=True)
    env = CarFollowingEnv("acc", scen)
    for i in range(len(scen)):
        obs, _ = env.reset(options={"scenario": scen[i]})
        total, steps = 0.0, 0
        while True:
            obs, r, terminated, truncated, info = env.step(feedback_policy(obs[None])[0])
            total, steps = total + r, steps + 1
            if terminated or truncated:
                break
        assert steps == batched.steps[i]
        assert total == pytest.approx(batched.returns[i], abs=1e-12)
        assert info["outcome"] == batched.outcome_names()[i]
        single = env.episode_trace()
        for name in single:
            np.testing.assert_array_equal(single[name], batched.trace[name][i, : steps + 1])


def test_exported_episode_checks_against_the_shipped_specs(tmp_path, constant_scenarios, capsys):
    env = CarFollowingEnv("ba", constant_scenarios(30.0, 15.0, accel=-8.0))
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(np.array([0.0], np.float32))
    trace = env.episode_trace()
    assert trace.times[1] == pytest.approx(0.04)
    write_trace(trace, tmp_path / "crash.csv")
    for spec in ("ba.mtl", "acc.mtl"):
        assert (
            mtl_main(["check", str(tmp_path / "crash.csv"), str(SPECS_DIR / "frarl" / spec)]) == 1
        )
    assert "safety" in capsys.readouterr().out
    # a safe episode (slow leader far ahead, ego coasting at the same speed) satisfies safety
    env = CarFollowingEnv("ba", constant_scenarios(10.0, 40.0))
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.array([0.0], np.float32))
    write_trace(env.episode_trace(), tmp_path / "safe.csv")
    code = mtl_main(["check", str(tmp_path / "safe.csv"), str(SPECS_DIR / "frarl" / "ba.mtl")])
    assert code == 0
