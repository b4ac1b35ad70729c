"""Issue 26 item 3: the lane-keeping domain (frarl/LaneKeeping-v0), a scenario env for FRARL.

The dynamics against hand-computed values (the steady-state yaw-rate gain of the linear
bicycle, Rajamani sec. 3.2) and against an independent fine integration of its ODE; the
scenario protocol (gymnasium's and SB3's checkers, ``frarl.check_scenario_env``, RARL's
override, the resume hooks); the naturalistic and held-out distributions; ``frarl train`` on
the shipped config at a few hundred steps.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import frarl
from frarl.cli import main
from frarl.examples import lane_keeping as lk
from mtlfalsify.errors import ConfigError
from mtlfalsify.spec import load


def scenario(offset0=0.0, heading0=0.0, curvature=0.0, wind=0.0) -> dict:
    """A scenario of constant signals."""
    return {
        "offset0": offset0,
        "heading0": heading0,
        "curvature": np.full(lk.STEPS + 1, curvature),
        "wind": np.full(lk.STEPS + 1, wind),
    }


def test_the_env_passes_gymnasiums_and_sb3s_checkers():
    env = gym.make("frarl/LaneKeeping-v0").unwrapped
    gym_check_env(env)
    sb3_check_env(env, warn=True)


def test_check_scenario_env_accepts_the_registered_env_its_space_and_spec():
    spec = load(str(lk.SPEC_PATH))
    frarl.check_scenario_env("frarl/LaneKeeping-v0", lk.search_space(), spec)


def test_steady_state_yaw_rate_is_the_bicycles_gain():
    """Constant steering delta: r -> V delta / (L + K V^2), K = m (l_r / C_f - l_f / C_r) / L."""
    ad, bd = lk.discretise()
    v, delta = lk.SPEED, 0.01
    m, lf, lr, cf, cr = (lk.VEHICLE[k] for k in ("m", "lf", "lr", "cf", "cr"))
    wheelbase = lf + lr
    gradient = m * (lr / cf - lf / cr) / wheelbase
    x = np.zeros(4)
    for _ in range(300):  # 30 s: the lateral modes decay in well under a second
        x = ad @ x + bd @ np.array([delta, 0.0, 0.0])
    assert x[3] == pytest.approx(v * delta / (wheelbase + gradient * v * v), rel=1e-9)


def test_the_exact_step_matches_a_fine_rk4_integration_of_the_ode():
    ad, bd = lk.discretise()
    a_full, b_full = lk.discretise(dt=1e-9)  # A ~ (A_d - I) / dt for the ODE itself
    a = (a_full - np.eye(4)) / 1e-9
    b = b_full / 1e-9
    x0 = np.array([0.3, -0.02, 0.4, 0.05])
    u = np.array([0.03, 0.004, 900.0])
    x, h = x0.copy(), lk.DT / 1000
    f = lambda s: a @ s + b @ u  # noqa: E731
    for _ in range(1000):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(ad @ x0 + bd @ u, x, rtol=1e-5, atol=1e-8)


def test_the_ode_is_the_documented_one():
    """Spot entries of A and B from the module docstring's equations."""
    a_full, b_full = lk.discretise(dt=1e-9)
    a, b = (a_full - np.eye(4)) / 1e-9, b_full / 1e-9
    m, iz, lf, cf, cr = (lk.VEHICLE[k] for k in ("m", "iz", "lf", "cf", "cr"))
    v = lk.SPEED
    assert a[0, 1] == pytest.approx(v, rel=1e-6)  # e_y' = v_y + V e_psi
    assert a[2, 2] == pytest.approx(-(cf + cr) / (m * v), rel=1e-6)
    assert b[1, 1] == pytest.approx(-v, rel=1e-6)  # e_psi' = r - V kappa
    assert b[3, 0] == pytest.approx(lf * cf / iz, rel=1e-6)
    assert b[2, 2] == pytest.approx(1 / m, rel=1e-6)


def test_wind_force_is_the_documented_formula():
    expected = 0.5 * 1.2 * 2.2 * (400.0 + 100.0) * 2.5 * math.atan(10.0 / 20.0)
    assert lk.wind_force(10.0) == pytest.approx(expected, rel=1e-12)
    assert lk.wind_force(-10.0) == -lk.wind_force(10.0)


def test_a_straight_calm_road_keeps_the_car_where_it_started():
    env = lk.LaneKeepingEnv()
    env.reset(options={"scenario": scenario(offset0=0.2)})
    for _ in range(lk.STEPS):
        _obs, reward, terminated, truncated, info = env.step(np.zeros(1))
    assert info["signals"]["offset"] == pytest.approx(0.2, abs=1e-12)
    assert reward == pytest.approx(1 - 0.5 * (0.2 / 0.85) ** 2)
    assert truncated
    assert not terminated


def test_crosswind_pushes_the_car_off_the_road_without_steering():
    env = lk.LaneKeepingEnv()
    env.reset(options={"scenario": scenario(wind=15.0)})
    offsets, rewards = [], []
    for _ in range(lk.STEPS):
        _, reward, terminated, _, info = env.step(np.zeros(1))
        offsets.append(info["signals"]["offset"])
        rewards.append(reward)
        if terminated:
            break
    assert terminated
    assert offsets[-1] > lk.ROAD_EDGE
    assert min(rewards) >= 0.1  # a step alive always pays: leaving the road never does


def test_rarl_override_lasts_one_step_and_is_what_the_signals_report():
    env = lk.LaneKeepingEnv()
    env.reset(options={"scenario": scenario()})
    env.set_next_input({"wind": 12.0})
    _, _, _, _, info = env.step(np.zeros(1))
    assert env._wind[0] == 12.0
    assert env._wind[1] == 0.0
    assert info["signals"]["wind"] == 0.0  # the next step's wind: the scenario's own
    assert info["signals"]["ay"] > 0.0


def test_the_resume_hooks_continue_the_episode_bit_for_bit():
    env = gym.make("frarl/LaneKeeping-v0").unwrapped
    env.reset(seed=3)
    for _ in range(7):
        env.step(np.array([0.2]))
    env.set_next_input({"curvature": 0.004})
    saved = env.episode_state()
    twin = lk.LaneKeepingEnv()
    twin.reset(seed=99)
    twin.restore_episode_state(saved)
    for u in (0.1, -0.3, 0.5):
        a, b = env.step(np.array([u])), twin.step(np.array([u]))
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        assert a[4] == b[4]


def test_a_scenario_missing_a_name_is_a_config_error():
    with pytest.raises(ConfigError, match="'wind'"):
        lk.LaneKeepingEnv().reset(options={"scenario": {"offset0": 0.0, "heading0": 0.0}})
    with pytest.raises(ConfigError, match="max_steer"):
        lk.LaneKeepingEnv(max_steer=0.0)


def test_the_1_minus_cos_gust_has_its_shape():
    g = lk.gust(6.0, start=2.0, duration=2.0)
    t = np.arange(lk.STEPS + 1) * lk.DT
    assert g[np.isclose(t, 3.0)] == pytest.approx(6.0)  # the peak at the middle
    assert np.all(g[(t < 2.0 - 1e-9) | (t > 4.0 + 1e-9)] == 0.0)
    assert np.all(g >= 0.0)


def test_dryden_turbulence_has_its_scale_and_intensity():
    """MIL-F-8785C at 6.6 ft: L = 15.4 m, sigma = 1.52 m/s (light); the AR(1) keeps sigma."""
    assert pytest.approx(15.41, abs=0.01) == lk.DRYDEN_SCALE
    assert pytest.approx(1.521, abs=0.001) == lk.DRYDEN_SIGMA
    rng = np.random.default_rng(0)
    # no gusts: the wind is its mean (U(-4, 4): variance 16/3) plus turbulence
    winds = np.stack([lk.crosswind(rng, p_gust=0.0) for _ in range(4000)])
    variance = winds.var(axis=0).mean()
    assert variance == pytest.approx(16 / 3 + lk.DRYDEN_SIGMA**2, rel=0.05)


def test_naturalistic_roads_are_clothoid_roads_of_rural_radii():
    rng = np.random.default_rng(1)
    roads = np.stack([lk.road_curvature(rng) for _ in range(300)])
    assert np.abs(roads).max() <= 1 / 250 + 1e-15
    assert (np.abs(roads) > 1e-4).any(axis=1).mean() > 0.5  # most windows hold a bend
    # curvature is piecewise linear in distance: second differences vanish but at the knots
    kinks = np.abs(np.diff(roads, 2, axis=1)) > 1e-12
    assert kinks.sum(axis=1).max() <= 8


def test_held_out_set_is_reproducible_inside_the_space_and_harder():
    space = lk.search_space()
    test = lk.held_out_scenarios(400, seed=5)
    again = lk.held_out_scenarios(400, seed=5)
    for name in lk.SCENARIO_NAMES:
        np.testing.assert_array_equal(test[name], again[name])
    for name, signal in space.inputs.items():
        assert test[name].shape == (400, space.times.size)
        lo, hi = signal.bounds
        assert test[name].min() >= lo
        assert test[name].max() <= hi
    nat = lk.naturalistic_scenarios(np.random.default_rng(5), 400)
    assert np.abs(test["wind"]).max(axis=1).mean() > np.abs(nat["wind"]).max(axis=1).mean()
    assert (np.abs(test["curvature"]).max(axis=1) > 1 / 250).mean() > 0.05  # tight bends
    calm = lk.held_out_scenarios(400, seed=5, p_strong=0.0)
    assert np.abs(calm["curvature"]).max() <= 1 / 250 + 1e-15


def test_frarl_train_runs_the_shipped_config(tmp_path):
    config = yaml.safe_load(lk.CONFIG_PATH.read_text(encoding="utf-8"))
    config.update(total_steps=640, warmup_steps=128, seed=1)
    config["ppo"].update(n_steps=64, batch_size=64, n_epochs=1)
    config["env"]["n_envs"] = 2
    config["falsification"].update(
        spec=str(lk.SPEC_PATH), every_iterations=1, n_scenarios=2, budget=20, max_runs=1
    )
    config["evaluation"] = {"every_steps": 256, "n_scenarios": 4}
    config["checkpoint"] = {"every_steps": 0}
    path = tmp_path / "lk.yaml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    rows = (tmp_path / "run" / "falsification_log.csv").read_text().splitlines()
    methods = [row.split(",")[2] for row in rows[1:]]
    assert methods[:3] == ["cross-entropy", "cma", "uniform"]  # the portfolio, in turn


def test_the_reference_controller_keeps_the_lane_on_the_whole_space():
    """A witness that the spec holds on the search space (a certificate is reachable).

    Its LQR gain makes the exact step stable (spectral radius < 1); on 200 uniform draws of
    the space, edges of the curvature and wind ranges included, it never leaves the lane.
    """
    policy = lk.reference_controller()
    ad, bd = lk.discretise()
    env = lk.LaneKeepingEnv()
    obs, _ = env.reset(options={"scenario": scenario(offset0=0.3)})
    assert policy(obs)[0, 0] < 0.0  # steers back towards the centre
    closed = []  # the linear gain, probed with small states (no saturation)
    for column in 1e-4 * np.eye(4):
        state_obs = np.zeros(8)
        state_obs[:4] = column / np.array([lk.HALF_LANE, 0.05, 1.0, 0.2])
        closed.append(policy(state_obs)[0, 0] * 0.1 / 1e-4)
    a_closed = ad + np.outer(bd[:, 0], closed)
    assert np.abs(np.linalg.eigvals(a_closed)).max() < 1.0
    report = frarl.evaluate_policy(
        policy, "frarl/LaneKeeping-v0", str(lk.SPEC_PATH), lk.search_space(), n=200, seed=3
    )
    assert report["violation_rate"] == 0.0
    assert report["min_robustness"] > 0.2


def test_the_adversary_attacks_smooth_equal_step_and_free_step_signals_of_one_box():
    smooth, stepped, free = lk.adversary_spaces()
    assert smooth.inputs == lk.search_space().inputs
    for name, signal in stepped.inputs.items():
        assert signal.interpolation == "constant"
        assert signal.bounds == smooth.inputs[name].bounds == free.inputs[name].bounds
        assert free.inputs[name].interpolation == "constant"
        assert free.inputs[name].control_points == 2 * signal.control_points
        assert free.inputs[name].min_dwell == pytest.approx(10.0 / 64)  # 1/4 of an equal one
    assert stepped.initial == smooth.initial == free.initial
    np.testing.assert_array_equal(free.times, smooth.times)
    spec = load(str(lk.SPEC_PATH))
    frarl.check_scenario_env("frarl/LaneKeeping-v0", [smooth, stepped, free], spec)
