"""FRARL's counterexamples are real and used in training; RARL alternates as configured."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.logger import configure

from frarl.car_following.envs.closed_loop import ClosedLoopSystem
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.training.data import scenario_set
from frarl.car_following.training.envs import base_env, make_vec_env, spec_for
from frarl.car_following.training.falsification import (
    falsify_policy,
    frarl_callback,
    pool_scenarios,
)
from frarl.car_following.training.rarl import CarFollowingAdversary, make_role_env
from frarl.counterexamples import find_counterexamples
from frarl.rarl import InputControlledVecEnv
from frarl.training.ppo import make_ppo


def accelerate(obs):
    """Full throttle whatever happens: crashes into any leader that is not faster."""
    return np.ones((len(obs), 1), dtype=np.float32)


def test_falsified_scenarios_are_real_counterexamples(tiny):
    cfg = tiny("frarl")
    scenarios, cost = falsify_policy(accelerate, cfg, n_scenarios=4, seed=0)
    assert scenarios is not None
    assert len(scenarios) == 4
    assert cost["verified"] == 4
    assert cost["simulations"] > 0
    assert cost["min_robustness"] < 0
    # re-simulated independently of the falsifier: every one violates G(!collision & !reverse)
    replay = rollout("ba", accelerate, scenarios, record=True)
    rho = spec_for(cfg).robustness(replay.trace)
    assert (np.asarray(rho) < 0).all()
    assert set(replay.outcome_names()) <= {"collision", "reverse"}
    # and the start rule holds: the leader starts at least s_safe away
    v = scenarios.v_lead0
    assert (scenarios.gap0 >= 0.3 * v - 1e-9).all()


def test_a_policy_that_cannot_fail_yields_no_counterexamples(tiny):
    # slow traffic (v <= 5 m/s, leader at least s_safe ahead): an ego that brakes at a_max at
    # once stops within v^2 / (2 a_max) <= s_safe; near standstill it halves its speed per
    # step and coasts below 1 um/s, so float32 observations cannot round it into reverse
    # (aiming at exactly v = 0, or removing 99.9% per step, does: the falsifier found both)
    cfg = tiny("frarl", falsification={"velocity_bounds": [0.0, 5.0], "budget": 50, "max_runs": 1})

    def stop_then_hold(obs):
        v_ego = obs[:, 2] * 30.0
        brake = np.where(v_ego > 1e-6, np.minimum(1.0, 0.5 * v_ego / 0.4), 0.0)
        return -brake[:, None].astype(np.float32)

    scenarios, cost = falsify_policy(stop_then_hold, cfg, n_scenarios=4, seed=0)
    assert scenarios is None
    assert cost["found"] == 0
    assert cost["min_robustness"] >= 0


def _callback_on(env, model, cfg):
    """The run's FRARL callback, initialised on ``model`` as ``learn`` would."""
    callback = frarl_callback(cfg)
    model.set_logger(configure(None, []))
    callback.init_callback(model)
    return callback


def test_falsified_scenarios_are_what_the_training_env_plays(tiny):
    cfg = tiny("frarl", falsification={"mixing_ratio": 1.0})
    train_set = scenario_set(cfg.env, "train")
    env = make_vec_env(cfg, train_set, seed=0)
    model = make_ppo(cfg.ppo, env, seed=0)
    callback = _callback_on(env, model, cfg)
    # the first round is due at the first boundary past the warm-up
    model.num_timesteps = cfg.adversary_start_iteration * cfg.rollout_steps
    assert callback.due(model.num_timesteps)
    callback.on_rollout_start()
    assert callback.rounds == 1
    pool = pool_scenarios(callback.pool.arrays)
    assert len(pool) > 0
    base = base_env(env)
    # every new episode starts from a pooled scenario: initial gap, speed and accelerations
    env.reset()
    sim = base._sim
    for row in range(sim.n):
        match = np.flatnonzero(
            np.isclose(pool.gap0, sim.gap[row]) & np.isclose(pool.v_lead0, sim.v_lead[row])
        )
        # corner candidates share their gap and speed: one of them has the accelerations too
        assert any(np.allclose(sim.lead_accel[row], pool.lead_accel[m], rtol=1e-7) for m in match)


def test_mixing_ratio_mixes_dataset_and_pool(tiny):
    cfg = tiny("frarl", falsification={"mixing_ratio": 0.5})
    train_set = scenario_set(cfg.env, "train")
    env = make_vec_env(cfg, train_set, seed=0)
    callback = _callback_on(env, make_ppo(cfg.ppo, env, seed=0), cfg)
    found, _ = find_counterexamples(
        ClosedLoopSystem("ba", accelerate), callback.spec, callback.space, n=4
    )
    callback.pool.add(found)
    callback.apply_pool(env)
    drawn = base_env(env).scenarios.sample(4000, np.random.default_rng(0))
    from_pool = np.isin(drawn.gap0, pool_scenarios(callback.pool.arrays).gap0)
    assert from_pool.mean() == pytest.approx(0.5, abs=0.03)


def test_falsification_rounds_follow_algorithm_one():
    from frarl.training.config import config_from_dict

    cfg = config_from_dict(
        {"method": "frarl", "warmup_steps": 200_000, "ppo": {"n_steps": 128}, "env": {"n_envs": 16}}
    )
    callback = frarl_callback(cfg)

    class Env:
        num_envs = 16

    callback.model = type("Model", (), {"n_steps": 128, "get_env": lambda self: Env()})()
    due = [step for step in range(0, 400_000, 2048) if callback.due(step)]
    assert due[0] == 98 * 2048  # first boundary past t_f = 200,000 (98 * 2048 = 200,704)
    exact = config_from_dict({"method": "frarl", "warmup_steps": 4096, "env": {"n_envs": 16}})
    assert exact.adversary_start_iteration == 3  # t > t_f: not at t = 4096 = t_f itself
    assert np.all(np.diff(due) == 10 * 2048)  # then every 10 PPO iterations


def test_leader_controlled_env_gives_the_adversary_the_leader(tiny):
    cfg = tiny("rarl", rarl={"accel_bounds": [-10.0, 3.0]})
    train_set = scenario_set(cfg.env, "test")
    env = InputControlledVecEnv(
        CarFollowingVecEnv(4, "ba", train_set, seed=0), {"a_lead": (-10.0, 3.0)}, "adversary"
    )

    class Coast:
        def predict(self, obs, deterministic=False):
            return np.zeros((len(obs), 1), dtype=np.float32), None

    env.opponent = Coast()
    env.reset()
    sim = env.venv._sim
    v0 = sim.v_lead.copy()
    env.step(-np.ones((4, 1), dtype=np.float32))
    np.testing.assert_allclose(sim.v_lead, np.maximum(v0 - 10.0 * 0.04, 0.0))  # full braking
    _, rewards, _, _ = env.step(np.ones((4, 1), dtype=np.float32))
    np.testing.assert_allclose(sim.a_lead, 3.0)  # +1 maps to the upper bound
    assert (rewards >= 0).all()  # r_adv = -r_BA


def test_adversary_reward_is_minus_the_protagonist_reward(tiny):
    cfg = tiny("rarl")
    scenarios = scenario_set(cfg.env, "test")[:4]
    inner = CarFollowingVecEnv(4, "ba", scenarios, seed=0)
    env = InputControlledVecEnv(inner, {"a_lead": (-10.0, 3.0)}, "adversary")

    class FullThrottle:
        def predict(self, obs, deterministic=False):
            return accelerate(obs), None

    env.opponent = FullThrottle()
    env.reset()
    total = np.zeros(4)
    for _ in range(200):
        _, rewards, _, _ = env.step(-np.ones((4, 1), dtype=np.float32))
        total += rewards
    assert (total >= 1).all()  # each car crashed at least once into the braking leader: +1


def test_rarl_alternates_n_mu_and_n_nu_iterations(tiny, tmp_path, monkeypatch):
    from frarl.training.trainer import train

    calls = []
    original = PPO.learn

    def recording_learn(self, total_timesteps, *args, **kwargs):
        role = (
            "nu"
            if isinstance(getattr(self.env, "venv", None), InputControlledVecEnv)
            and self.env.venv.role == "adversary"
            else "mu"
        )
        calls.append((role, total_timesteps))
        return original(self, total_timesteps, *args, **kwargs)

    monkeypatch.setattr(PPO, "learn", recording_learn)
    cfg = tiny("rarl", total_steps=2048, warmup_steps=512, evaluation={"every_steps": 0})
    train(cfg, tmp_path / "run", progress=False)
    rollout_steps = 256
    assert calls == [
        ("mu", 3 * rollout_steps),  # warm-up: until t > t_f = 512, no adversary
        ("nu", 1 * rollout_steps),  # N_nu = 1 adversary iteration, protagonist frozen
        ("mu", 2 * rollout_steps),  # N_mu = 2 protagonist iterations, adversary frozen
        ("nu", rollout_steps),
        ("mu", 2 * rollout_steps),
        ("nu", rollout_steps),
        ("mu", 1 * rollout_steps),  # the last round is cut at total_steps = 2048
    ]


def test_rarl_protagonist_faces_the_adversary_after_warmup(tiny):
    cfg = tiny("rarl", total_steps=1024, rarl={"accel_bounds": [-8.0, 2.0]})
    train_set = scenario_set(cfg.env, "train")
    env = make_role_env(cfg, train_set, seed=0, role="protagonist")
    inner = env.venv
    assert isinstance(inner, InputControlledVecEnv)  # the public wrapper, one input a_lead
    assert inner.bounds == {"a_lead": (-8.0, 2.0)}
    assert inner.opponent is None  # warm-up: the leader follows the dataset
    model = make_ppo(cfg.ppo, env, seed=0)
    adversary = CarFollowingAdversary(cfg, model, train_set)
    adversary.fit(None)  # warm-up to 768 (t > t_f = 512), then one round
    assert model.num_timesteps == 1024
    assert adversary.model.num_timesteps == 256  # N_nu = 1 iteration of 8 x 32 steps
    assert inner.opponent is adversary.model  # after the warm-up nu drives the leader
    assert adversary.env.venv.opponent is model  # the adversary trains against mu


def test_a_round_pools_distinct_counterexamples_when_a_corner_falsifies():
    # every run of a round used to open with the same corner phase, so a spec that only the
    # (1, 1) corner of the box violated filled the pool with copies of that one corner
    from frarl.counterexamples import collect_counterexamples
    from mtlfalsify import parse
    from mtlfalsify.falsify import SearchSpace
    from mtlfalsify.trace import Trace

    space = SearchSpace(initial={"a": (0.0, 1.0), "b": (0.0, 1.0)}, inputs={}, horizon=0.5, dt=0.1)

    class Sum:
        def simulate(self, x0, inputs, times):
            total = np.asarray(x0["a"]) + np.asarray(x0["b"])
            return Trace(times, {"s": total[:, None] * np.ones(len(times))})

    pool, robustness, cost = collect_counterexamples(
        Sum(), parse("G (s < 1.5)"), space, n=10, budget=40, max_runs=5, seed=0
    )
    rows = np.stack([pool["a"], pool["b"]], axis=1)
    assert len(rows) == cost["verified"] == 10
    assert len(np.unique(rows, axis=0)) == 10
    assert (robustness < 0).all()
    assert ((rows == 1.0).all(axis=1)).sum() == 1  # the corner once, from the first run
