"""Issue 25: the falsifier attacks the policy as it acts in training (wrappers, LSTM, Dict)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnvWrapper, VecFrameStack, VecNormalize

import frarl
from frarl.examples import pendulum
from frarl.gym_loop import closed_loop_of, unwrap_vec_env
from frarl.policy import deterministic_policy
from mtlfalsify.errors import ConfigError
from mtlfalsify.spec import load
from mtlfalsify.trace import Trace

SPEC = load(str(pendulum.SPEC_PATH))
SPACE = pendulum.search_space()
TINY = {"n_steps": 32, "batch_size": 64, "n_epochs": 1, "seed": 0}
NET = {"net_arch": [16]}


def pendulum_envs(n: int = 2, env_id: str = "frarl/Pendulum-v0", **kwargs):
    return make_vec_env(env_id, n, seed=0, wrapper_class=frarl.ScenarioWrapper, **kwargs)


def idle_callback(**kwargs) -> frarl.FrarlCallback:
    """A callback whose rounds never come (its checks and closed loop are what is tested)."""
    return frarl.FrarlCallback(SPEC, SPACE, warmup_steps=10**9, **kwargs)


def candidates(n: int, seed: int = 1):
    return SPACE.decode(np.random.default_rng(seed).random((n, SPACE.dim)))


def as_trained(model, env, x0, inputs, row: int) -> float:
    """The spec's robustness of ``model`` acting through the real VecEnv ``env`` on a scenario.

    What training does: ``predict(obs, deterministic=True)`` on the observations the wrapped
    VecEnv hands out, with a recurrent policy's state carried from ``episode_start``.
    """
    scenario = {k: np.asarray(v)[row : row + 1] for k, v in {**x0, **inputs}.items()}
    env.env_method("set_scenario_pool", scenario, 1.0)
    obs = env.reset()
    theta = [unwrap_vec_env(env).reset_infos[0]["signals"]["theta"]]
    state, start = None, np.ones(1, dtype=bool)
    while len(theta) < SPACE.times.size:
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, done, infos = env.step(action)
        theta.append(infos[0]["signals"]["theta"])
        start = done
        if done[0]:
            break
    theta += theta[-1:] * (SPACE.times.size - len(theta))  # held after the episode ends
    return float(SPEC.robustness(Trace(SPACE.times, {"theta": np.array(theta)})))


def test_the_falsifier_sees_vec_normalized_observations_with_frozen_statistics():
    venv = VecNormalize(pendulum_envs())
    model = PPO("MlpPolicy", venv, policy_kwargs=NET, **TINY)
    callback = idle_callback()
    model.learn(128, callback=callback)
    x0, inputs = candidates(6)
    falsified = SPEC.robustness(callback.closed_loop().simulate(x0, inputs, SPACE.times))
    check = VecNormalize(pendulum_envs(1), training=False, norm_reward=False)
    check.obs_rms = venv.obs_rms
    trained = [as_trained(model, check, x0, inputs, i) for i in range(6)]
    np.testing.assert_allclose(falsified, trained, rtol=0, atol=1e-6)
    # what the falsifier attacked before: the policy on raw observations, another policy
    raw = closed_loop_of(venv, deterministic_policy(model)).simulate(x0, inputs, SPACE.times)
    assert np.max(np.abs(SPEC.robustness(raw) - trained)) > 1e-3
    # the statistics are frozen: simulating does not move them
    mean = venv.obs_rms.mean.copy()
    callback.closed_loop().simulate(x0, inputs, SPACE.times)
    np.testing.assert_array_equal(venv.obs_rms.mean, mean)


def test_the_falsifier_stacks_frames_per_episode_as_vec_frame_stack_does():
    venv = VecFrameStack(VecNormalize(pendulum_envs()), n_stack=3)
    model = PPO("MlpPolicy", venv, policy_kwargs=NET, **TINY)
    callback = idle_callback()
    model.learn(64, callback=callback)
    x0, inputs = candidates(3)
    falsified = SPEC.robustness(callback.closed_loop().simulate(x0, inputs, SPACE.times))
    check = VecNormalize(pendulum_envs(1), training=False, norm_reward=False)
    check.obs_rms = venv.venv.obs_rms
    trained = [as_trained(model, VecFrameStack(check, 3), x0, inputs, i) for i in range(3)]
    np.testing.assert_allclose(falsified, trained, rtol=0, atol=1e-6)


class Shift(VecEnvWrapper):
    """A user's wrapper that moves every observation: unknown to the closed loop."""

    def reset(self):
        return self.venv.reset() + 1.0

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        return obs + 1.0, reward, done, infos


class DeclaredShift(Shift):
    def closed_loop_observation(self, obs):
        return obs + 1.0


def test_a_wrapper_of_unknown_effect_is_refused_before_the_first_step():
    model = PPO("MlpPolicy", Shift(pendulum_envs()), policy_kwargs=NET, **TINY)
    with pytest.raises(ConfigError, match=r"wrapped in Shift.*closed_loop_observation\(obs\)"):
        model.learn(64, callback=idle_callback())
    assert model.num_timesteps == 0


def test_a_wrapper_that_declares_its_transform_is_applied():
    venv = DeclaredShift(pendulum_envs())
    model = PPO("MlpPolicy", venv, policy_kwargs=NET, **TINY)
    callback = idle_callback()
    model.learn(64, callback=callback)
    x0, inputs = candidates(2)
    falsified = SPEC.robustness(callback.closed_loop().simulate(x0, inputs, SPACE.times))
    trained = [as_trained(model, DeclaredShift(pendulum_envs(1)), x0, inputs, i) for i in (0, 1)]
    np.testing.assert_allclose(falsified, trained, rtol=0, atol=1e-6)


def test_a_recurrent_policy_carries_its_lstm_state_through_each_episode():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    venv = pendulum_envs()
    kwargs = {"lstm_hidden_size": 8, "net_arch": [8]}
    model = sb3_contrib.RecurrentPPO("MlpLstmPolicy", venv, policy_kwargs=kwargs, **TINY)
    callback = frarl.FrarlCallback(SPEC, SPACE, n_scenarios=2, budget=20, max_runs=1)
    model.learn(128, callback=callback)  # a round at 64 (t > 0): the loop runs the LSTM
    assert [row["step"] for row in callback.history] == [64]
    x0, inputs = candidates(3)
    falsified = SPEC.robustness(callback.closed_loop().simulate(x0, inputs, SPACE.times))
    trained = [as_trained(model, pendulum_envs(1), x0, inputs, i) for i in range(3)]
    np.testing.assert_allclose(falsified, trained, rtol=0, atol=1e-6)


class DictPendulum(pendulum.GustyPendulumEnv):
    """The pendulum observed as a Dict: the angle and rate apart from the last torque."""

    def __init__(self) -> None:
        super().__init__()
        box = self.observation_space
        self.observation_space = gym.spaces.Dict(
            {
                "motion": gym.spaces.Box(box.low[:2], box.high[:2], dtype=np.float32),
                "torque": gym.spaces.Box(box.low[2:], box.high[2:], dtype=np.float32),
            }
        )

    def _obs(self):
        flat = super()._obs()
        return {"motion": flat[:2], "torque": flat[2:]}


def test_a_dict_observation_goes_through_the_policys_own_preprocessing():
    venv = make_vec_env(DictPendulum, 2, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MultiInputPolicy", venv, policy_kwargs=NET, **TINY)
    callback = frarl.FrarlCallback(
        SPEC, SPACE, n_scenarios=2, budget=20, max_runs=1, env_fn=DictPendulum
    )
    model.learn(128, callback=callback)
    assert [row["step"] for row in callback.history] == [64]
    x0, inputs = candidates(3)
    falsified = SPEC.robustness(callback.closed_loop().simulate(x0, inputs, SPACE.times))
    check = make_vec_env(DictPendulum, 1, seed=0, wrapper_class=frarl.ScenarioWrapper)
    trained = [as_trained(model, check, x0, inputs, i) for i in range(3)]
    np.testing.assert_allclose(falsified, trained, rtol=0, atol=1e-6)


def test_a_stateful_policy_on_a_batched_closed_loop_is_refused_before_the_first_step():
    from frarl.car_following.envs.closed_loop import default_search_space
    from frarl.car_following.envs.vec_env import CarFollowingVecEnv
    from frarl.car_following.scenarios import random_scenarios
    from mtlfalsify.resources import shipped_spec

    venv = VecFrameStack(CarFollowingVecEnv(2, "ba", random_scenarios(4, seed=0), seed=0), 2)
    model = PPO("MlpPolicy", venv, policy_kwargs=NET, **TINY)
    callback = frarl.FrarlCallback(
        shipped_spec("frarl/ba.mtl"), default_search_space("ba"), spec_name="safety"
    )
    with pytest.raises(ConfigError, match=r"VecFrameStack keeps state.*pass env_fn="):
        model.learn(64, callback=callback)
    assert model.num_timesteps == 0


def test_subprocess_training_envs_get_the_pool_and_copies_here_are_falsified():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = pendulum_envs(env_id="frarl:frarl/Pendulum-v0", vec_env_cls=SubprocVecEnv)
    try:
        model = PPO("MlpPolicy", venv, policy_kwargs=NET, **TINY)
        callback = frarl.FrarlCallback(SPEC, SPACE, n_scenarios=2, budget=20, max_runs=1)
        model.learn(128, callback=callback)
        assert [row["step"] for row in callback.history] == [64]
        assert len(callback.pool) > 0  # an untrained pendulum falls under strong gusts
        venv.reset()  # the training envs, in their processes, now play the pool
        pooled = set(np.round(callback.pool.arrays["theta0"], 9))
        assert {round(float(t), 9) for t in venv.get_attr("theta")} <= pooled
    finally:
        venv.close()
