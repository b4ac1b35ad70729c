"""FRARL as a library: the public callback, wrapper and closed loop on BA and on the pendulum."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecMonitor

import frarl
from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.closed_loop import ClosedLoopSystem, default_search_space
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.training.data import scenario_set
from frarl.car_following.training.envs import base_env
from frarl.car_following.training.falsification import pool_scenarios
from frarl.examples import pendulum
from frarl.gym_loop import GymClosedLoop
from frarl.training.ppo import make_ppo
from frarl.training.run_folder import RunFolder
from frarl.training.trainer import train
from mtlfalsify.errors import ConfigError, MtlError
from mtlfalsify.falsify import InputSignal, SearchSpace
from mtlfalsify.resources import shipped_spec


def accelerate(obs):
    """Full throttle: crashes into any leader that is not faster."""
    return np.ones((len(obs), 1), dtype=np.float32)


def test_public_api_reproduces_frarl_train_bit_for_bit(tiny, tmp_path):
    cfg = tiny("frarl")
    out = train(cfg, tmp_path / "cli", progress=False)
    by_cli = PPO.load(RunFolder(out).model)
    # the same run written as a user would: their PPO, their VecEnv, the public callback
    env = VecMonitor(CarFollowingVecEnv(8, "ba", scenario_set(cfg.env, "train"), seed=cfg.seed))
    model = make_ppo(cfg.ppo, env, seed=cfg.seed)
    space = SearchSpace(  # the paper's space of eq. (7): the leader's x0 and acceleration
        initial={"gap_offset": (0.0, 40.0), "v_lead0": (10.0, 40.0)},
        inputs={"a_lead": InputSignal((-10.0, 3.0), 11, "pchip")},
        horizon=20.0,
        dt=0.04,
    )
    callback = frarl.FrarlCallback(
        shipped_spec("frarl/ba.mtl"),
        space,
        spec_name="safety",
        every_iterations=2,
        n_scenarios=4,
        warmup_steps=512,
        budget=100,
        max_runs=2,
    )
    model.learn(cfg.total_steps, callback=callback)
    for name, value in by_cli.policy.state_dict().items():
        assert torch.equal(value, model.policy.state_dict()[name]), name
    assert callback.rounds == 3  # boundaries 768, 1280, 1792 (t > t_f = 512, every 2 iterations)
    saved = pool_scenarios(callback.pool.arrays)
    from frarl.car_following.scenarios.base import ScenarioSet

    cli_pool = ScenarioSet.load(RunFolder(out).pool)
    np.testing.assert_array_equal(saved.lead_accel, cli_pool.lead_accel)
    # after the warm-up the training env plays the pool (mixing ratio 1)
    assert base_env(env).scenarios.name == "pool"


def test_callback_on_the_pendulum_trains_on_its_counterexamples(tmp_path):
    venv = make_vec_env("frarl/Pendulum-v0", n_envs=2, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = frarl.FrarlCallback(
        pendulum.SPEC_PATH,
        pendulum.search_space(),
        every_iterations=2,
        warmup_steps=300,
        n_scenarios=3,
        budget=60,
        max_runs=2,
    )
    model.learn(1280, callback=callback)
    model.logger.close()
    # 256 steps per iteration: first boundary with t > 300 is 512, then every 2 iterations
    assert [row["step"] for row in callback.history] == [512, 1024]
    assert len(callback.pool) > 0
    # the rounds are in SB3's log
    log = (tmp_path / "progress.csv").read_text().splitlines()
    assert "falsifier/pool_size" in log[0]
    # every training env now starts from a pooled counterexample
    pooled = set(np.round(callback.pool.arrays["theta0"], 9))
    obs = venv.reset()
    assert {round(float(theta), 9) for theta in venv.get_attr("theta")} <= pooled
    assert obs.shape == (2, 3)


def test_a_training_env_without_the_pool_hook_is_a_clear_error():
    venv = make_vec_env("frarl/Pendulum-v0", n_envs=1, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    callback = frarl.FrarlCallback(pendulum.SPEC_PATH, pendulum.search_space())
    with pytest.raises(ConfigError, match=r"wrap them in frarl\.ScenarioWrapper"):
        model.learn(64, callback=callback)


@pytest.mark.parametrize(
    ("method", "options", "message"),
    [
        ("gradiant", None, "did you mean 'gradient'"),
        ("cross-entropy", {"popsize": 3}, "has no option 'popsize'"),
        ("gradient", {"chains": 0}, "chains must be a positive integer"),
        ("gradient", None, "needs a differentiable system"),  # the pendulum's loop is gym's
    ],
)
def test_a_bad_falsifier_fails_before_the_first_step(method, options, message):
    venv = make_vec_env("frarl/Pendulum-v0", n_envs=1, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    space = pendulum.search_space()
    callback = frarl.FrarlCallback(pendulum.SPEC_PATH, space, method=method, options=options)
    with pytest.raises(MtlError, match=message):  # ConfigError; UnknownNameError for a name
        model.learn(640, callback=callback)
    assert model.num_timesteps == 0  # not after the warm-up: before any step


def test_the_looped_gym_closed_loop_equals_the_batched_one():
    space = default_search_space("ba")
    points = np.random.default_rng(0).random((6, space.dim))
    x0, inputs = space.decode(points)
    looped = GymClosedLoop(lambda: CarFollowingEnv("ba"), accelerate).simulate(
        x0, inputs, space.times
    )
    batched = ClosedLoopSystem("ba", accelerate).simulate(x0, inputs, space.times)
    for name in ("gap", "v_ego", "v_lead"):
        np.testing.assert_array_equal(looped[name], batched[name])


def test_the_scenario_wrapper_mixes_pool_and_own_scenarios():
    env = frarl.ScenarioWrapper(pendulum.GustyPendulumEnv())
    pool = {"theta0": np.array([0.55]), "gust": np.zeros((1, 101))}
    env.set_scenario_pool(pool, 0.5)
    env.reset(seed=1)
    starts = [env.reset()[1]["signals"]["theta"] for _ in range(400)]
    assert np.mean(np.isclose(starts, 0.55)) == pytest.approx(0.5, abs=0.08)
    with pytest.raises(ConfigError, match="mixing_ratio"):
        env.set_scenario_pool(pool, 1.5)


def test_rarl_on_the_pendulum_gives_the_adversary_the_gust():
    from frarl import rarl

    def env(role):
        return rarl.InputControlledVecEnv(
            make_vec_env("frarl/Pendulum-v0", n_envs=2, seed=0), pendulum.search_space(), role
        )

    kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 1, "seed": 0}
    protagonist = PPO("MlpPolicy", env("protagonist"), **kwargs)
    adversary = PPO("MlpPolicy", env("adversary"), **kwargs)
    assert adversary.action_space.shape == (1,)  # one action per input signal: the gust
    rarl.learn(protagonist, adversary, 512, warmup_steps=128, protagonist_iterations=2)
    assert protagonist.num_timesteps == 512
    # warm-up to t = 256 (first boundary past 128), then one round: 1 adversary + 2 own iterations
    assert adversary.num_timesteps == 128
    # the adversary's actions are the gusts the protagonist's env applied
    pro = protagonist.get_env()
    pro.reset()
    pro.step(np.zeros((2, 1), dtype=np.float32))
    applied = [env_.unwrapped._gust[0] for env_ in pro.venv.envs]
    assert all(-4.5 <= g <= 4.5 for g in applied)
    adversary_env = adversary.get_env()
    adversary_env.reset()
    adversary_env.step(np.array([[1.0], [-0.5]], dtype=np.float32))
    gusts = [env_.unwrapped._gust[0] for env_ in adversary_env.venv.envs]
    assert gusts == [4.5, -0.5 * 4.5]


def _pendulum_config(method, **falsification):
    from frarl.training.config import config_from_dict

    space = {
        "initial": {"theta0": [-0.1, 0.1]},
        "inputs": {"gust": {"bounds": [-4.5, 4.5], "control_points": 6}},
        "horizon": 5.0,
        "dt": 0.05,
    }
    return config_from_dict(
        {
            "method": method,
            "total_steps": 1024,
            "warmup_steps": 300,
            "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
            "env": {"id": "frarl/Pendulum-v0", "kwargs": {"max_torque": 6.0}, "n_envs": 2},
            "evaluation": {"n_scenarios": 16},  # learning-curve points at steps 0 and 1024
            "falsification": {
                "spec": str(pendulum.SPEC_PATH),
                "space": space,
                "every_iterations": 1,
                "n_scenarios": 3,
                "budget": 60,
                "max_runs": 1,
                **falsification,
            },
        }
    )


@pytest.mark.parametrize("method", ["frarl", "rarl"])
def test_frarl_train_runs_a_user_env_from_its_config(tmp_path, method):
    import csv

    out = train(_pendulum_config(method), tmp_path / method, progress=False)
    run = RunFolder(out)
    assert run.read_status()["state"] == "finished"
    assert PPO.load(run.model).num_timesteps == 1024
    if method == "frarl":  # rounds at 512 and 768 (first boundary past 300, then every one)
        with run.falsification_log.open() as handle:
            rounds = list(csv.DictReader(handle))
        assert [int(r["step"]) for r in rounds] == [512, 768]
        assert int(rounds[-1]["pool"]) > 0
    else:  # frarl.rarl.learn: warm-up to 512 (first boundary past 300), one round of N_nu = 1
        assert PPO.load(run.adversary).num_timesteps == 256
        with run.progress_csv.open() as handle:
            logged = [r["rarl/adversary_steps"] for r in csv.DictReader(handle)]
        assert [int(x) for x in logged if x] == [256]


def test_user_env_config_errors_name_the_key(tmp_path):
    from frarl.training.config import config_from_dict

    with pytest.raises(ConfigError, match=r"falsification\.space is needed for method frarl"):
        config_from_dict(
            {"method": "frarl", "env": {"id": "x:Y-v0"}, "falsification": {"spec": "a"}}
        )
    with pytest.raises(ConfigError, match=r"falsification\.space needs horizon and dt"):
        _pendulum_config("frarl", space={"horizon": 5.0, "dt": 0.05, "input": {}})
    cfg = _pendulum_config("ppo")
    unknown = type(cfg)(**{**cfg.__dict__, "env": type(cfg.env)(id="no_such_pkg:Env-v0")})
    with pytest.raises(ConfigError, match=r"env\.id: cannot make 'no_such_pkg:Env-v0'"):
        train(unknown, tmp_path / "unknown", progress=False)


@pytest.mark.parametrize(
    "name", ["frarl.scenario_env", "frarl.examples.pendulum", "mtlfalsify.falsify.space"]
)
def test_docstring_examples_run(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0
    assert result.failed == 0


def test_the_native_vec_env_speaks_the_scenario_env_protocol():
    from frarl.car_following.scenarios import random_scenarios

    venv = CarFollowingVecEnv(3, "ba", random_scenarios(8, seed=0), seed=0)
    scenario = {"gap_offset": 5.0, "v_lead0": 20.0, "a_lead": np.full(501, -2.0)}
    venv.set_options([{}, {"scenario": scenario}, {}])
    venv.reset()
    # the leader starts at the floor max(s_safe, 1 m) + 5 m with v_ego0 = v_lead0: 6 + 5
    assert venv.reset_infos[1]["signals"]["gap"] == pytest.approx(0.3 * 20.0 + 5.0)
    assert venv.reset_infos[1]["signals"]["v_lead"] == 20.0
    _, _, _, infos = venv.step(np.zeros((3, 1), dtype=np.float32))
    assert infos[1]["signals"]["a_lead"] == pytest.approx(-2.0)
    assert {"gap", "v_ego", "v_lead"} <= set(infos[0]["signals"])


def test_a_pool_checkpointed_by_older_versions_still_loads(tmp_path):
    from frarl.car_following.training.falsification import load_checkpoint_pool

    values = {"gap_offset": np.array([3.0, 0.5]), "v_lead0": np.array([20.0, 12.0])}
    values["a_lead"] = np.linspace(-3, 1, 2 * 501).reshape(2, 501)
    pool_scenarios(values).save(tmp_path / "pool.npz")  # the ScenarioSet format of before
    pool = load_checkpoint_pool(tmp_path / "pool.npz", capacity=10)
    again = pool_scenarios(pool.arrays)
    np.testing.assert_allclose(again.gap0, pool_scenarios(values).gap0, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(again.lead_accel, pool_scenarios(values).lead_accel)
