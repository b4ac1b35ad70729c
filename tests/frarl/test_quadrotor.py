"""Issue 26 item 3: the quadrotor station-keeping domain (frarl/Quadrotor-v0), a scenario env.

The dynamics against hand-computed values (the pitch lag's exact step, the drift in a
constant wind in closed form, free fall at low thrust) and against an independent fine RK4
integration of the ODE; the scenario protocol (gymnasium's and SB3's checkers,
``frarl.check_scenario_env``, RARL's override, the resume hooks); the Dryden figures; the
naturalistic and held-out distributions; the witness controller; ``frarl train`` on the
shipped config at a few hundred steps.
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
from frarl.examples import disturbances
from frarl.examples import quadrotor as qr
from mtlfalsify.errors import ConfigError
from mtlfalsify.spec import load

G = qr.AIRFRAME["g"]


def scenario(x0=0.0, z0=0.0, wind=0.0, updraft=0.0) -> dict:
    """A scenario of constant signals."""
    return {
        "x0": x0,
        "z0": z0,
        "wind": np.full(qr.STEPS + 1, wind),
        "updraft": np.full(qr.STEPS + 1, updraft),
    }


def test_the_env_passes_gymnasiums_and_sb3s_checkers():
    env = gym.make("frarl/Quadrotor-v0").unwrapped
    gym_check_env(env)
    sb3_check_env(env, warn=True)


def test_check_scenario_env_accepts_the_registered_env_its_spaces_and_spec():
    spec = load(str(qr.SPEC_PATH))
    frarl.check_scenario_env("frarl/Quadrotor-v0", qr.adversary_spaces(), spec)


def test_hover_in_still_air_stays_exactly_at_the_station():
    env = qr.QuadrotorEnv()
    env.reset(options={"scenario": scenario(x0=0.3, z0=-0.2)})
    for _ in range(qr.STEPS):
        _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert (info["signals"]["x"], info["signals"]["z"]) == (0.3, -0.2)
    assert info["signals"]["thrust"] == pytest.approx(G)  # T = m g at a_T = 0
    assert reward == pytest.approx(1 - 0.5 * (0.3**2 + (0.2 / 0.5) ** 2))
    assert truncated
    assert not terminated


def test_the_pitch_follows_its_command_as_a_first_order_lag():
    """theta(t) = theta_cmd (1 - exp(-t / tau)) (RK4 at 0.01 s: error of order (h / tau)^5)."""
    state = np.zeros(5)
    for k in range(1, 11):
        state = qr.advance(state, np.array([0.0, 0.6]), 0.0, 0.0)
        expected = 0.5 * 0.6 * (1 - math.exp(-k * qr.DT / qr.AIRFRAME["tau"]))
        assert state[4] == pytest.approx(expected, rel=1e-6)


def test_low_thrust_falls_at_the_documented_rate():
    """a_T = -1: T = 0.2 m g, so v_z' = -0.8 g (drag in still air only second order)."""
    state = qr.advance(np.zeros(5), np.array([-1.0, 0.0]), 0.0, 0.0)
    assert state[3] == pytest.approx(-0.8 * G * qr.DT, rel=1e-3)  # drag: 2e-4 of it
    assert state[2] == 0.0


def test_an_uncontrolled_drone_drifts_with_the_wind_as_quadratic_drag_says():
    """Hover thrust, level: m v' = c (w - v)^2, so w - v(t) = 1 / (1/w + c t / m)."""
    c = 0.5 * qr.DRAG["rho"] * qr.DRAG["cda_x"]
    env = qr.QuadrotorEnv()
    env.reset(options={"scenario": scenario(wind=6.0)})
    for _ in range(40):  # 2 s
        _, _, terminated, _, info = env.step(np.zeros(2))
    assert not terminated
    expected = 6.0 - 1.0 / (1.0 / 6.0 + c * 2.0 / qr.AIRFRAME["m"])
    assert info["signals"]["vx"] == pytest.approx(expected, rel=1e-8)


def test_the_step_matches_a_fine_rk4_integration_of_the_ode():
    """The env's RK4 at 0.01 s against RK4 at 10,000 steps a second, over 1 s."""
    m, tau = qr.AIRFRAME["m"], qr.AIRFRAME["tau"]
    cx = 0.5 * qr.DRAG["rho"] * qr.DRAG["cda_x"]
    cz = 0.5 * qr.DRAG["rho"] * qr.DRAG["cda_z"]
    action, wind, updraft = np.array([0.3, -0.4]), 7.0, -2.0
    thrust, command = m * G * (1 + 0.8 * action[0]), 0.5 * action[1]

    def f(s: np.ndarray) -> np.ndarray:
        _, _, vx, vz, th = s
        rx, rz = wind - vx, updraft - vz
        return np.array([
            vx,
            vz,
            (thrust * math.sin(th) + cx * abs(rx) * rx) / m,
            (thrust * math.cos(th) - m * G + cz * abs(rz) * rz) / m,
            (command - th) / tau,
        ])  # fmt: skip

    start = np.array([0.1, -0.05, 0.5, -0.2, 0.1])
    fine, h = start.copy(), 1e-4
    for _ in range(10_000):
        k1 = f(fine)
        k2 = f(fine + h / 2 * k1)
        k3 = f(fine + h / 2 * k2)
        k4 = f(fine + h * k3)
        fine = fine + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    coarse = start.copy()
    for _ in range(20):
        coarse = qr.advance(coarse, action, wind, updraft)
    np.testing.assert_allclose(coarse, fine, rtol=1e-6, atol=1e-8)


def test_a_strong_wind_takes_an_uncontrolled_drone_off_station():
    env = qr.QuadrotorEnv()
    env.reset(options={"scenario": scenario(wind=10.0)})
    rewards = []
    for _ in range(qr.STEPS):
        _, reward, terminated, _, info = env.step(np.zeros(2))
        rewards.append(reward)
        if terminated:
            break
    assert terminated
    assert info["signals"]["x"] > qr.LOST[0]
    assert min(rewards) >= 0.3  # a step alive always pays: getting lost never does


def test_rarl_override_lasts_one_step_and_is_what_the_signals_report():
    env = qr.QuadrotorEnv()
    env.reset(options={"scenario": scenario()})
    env.set_next_input({"wind": 9.0, "updraft": -2.0})
    _, _, _, _, info = env.step(np.zeros(2))
    assert (env._wind[0], env._updraft[0]) == (9.0, -2.0)
    assert (env._wind[1], env._updraft[1]) == (0.0, 0.0)
    assert info["signals"]["wind"] == 0.0  # the next step's wind: the scenario's own
    assert info["signals"]["vx"] > 0.0
    assert info["signals"]["vz"] < 0.0


def test_the_resume_hooks_continue_the_episode_bit_for_bit():
    env = gym.make("frarl/Quadrotor-v0").unwrapped
    env.reset(seed=3)
    for _ in range(7):
        env.step(np.array([0.2, -0.1]))
    env.set_next_input({"updraft": 1.5})
    saved = env.episode_state()
    twin = qr.QuadrotorEnv()
    twin.reset(seed=99)
    twin.restore_episode_state(saved)
    for a in ((0.1, 0.4), (-0.3, 0.0), (0.5, -0.9)):
        one, two = env.step(np.array(a)), twin.step(np.array(a))
        np.testing.assert_array_equal(one[0], two[0])
        assert one[1:5] == two[1:5]


def test_a_bad_scenario_or_render_mode_is_a_config_error():
    with pytest.raises(ConfigError, match="'updraft'"):
        qr.QuadrotorEnv().reset(options={"scenario": {"x0": 0.0, "z0": 0.0, "wind": [0.0]}})
    with pytest.raises(ConfigError, match="at least one sample"):
        qr.QuadrotorEnv().reset(options={"scenario": scenario() | {"wind": []}})
    with pytest.raises(ConfigError, match="render_mode"):
        qr.QuadrotorEnv(render_mode="human")


def test_render_draws_the_drone_inside_the_box():
    env = qr.QuadrotorEnv(render_mode="rgb_array")
    env.reset(options={"scenario": scenario(x0=0.5)})
    frame = env.render()
    assert frame.shape == (64, 64, 3)
    assert (frame[32, 33:42] == 0).all()  # the level bar centred 5 px right of the middle
    assert (frame[32, 23:33] == 255).all()  # inside the box, left of the drone
    assert frame[32, 22, 0] == 160  # the box's left edge


def test_dryden_at_ten_metres_has_its_scales_and_intensities():
    """MIL-F-8785C at 32.8 ft, W20 = 7.7 m/s: L_u = h / (0.177 + 0.000823 h)^1.2 = 67.4 m."""
    h_ft = 10.0 / 0.3048
    assert qr.DRYDEN["scale_u"] == pytest.approx(
        0.3048 * h_ft / (0.177 + 0.000823 * h_ft) ** 1.2, rel=1e-12
    )
    assert qr.DRYDEN["scale_u"] == pytest.approx(67.37, abs=0.01)
    assert qr.DRYDEN["sigma_u"] == pytest.approx(1.454, abs=0.001)
    assert (qr.DRYDEN["scale_w"], qr.DRYDEN["sigma_w"]) == (10.0, pytest.approx(0.77))
    rng = np.random.default_rng(0)
    samples = np.stack([
        disturbances.dryden_turbulence(rng, 50, sigma=2.0, scale=10.0, speed=5.0, dt=0.1)
        for _ in range(4000)
    ])  # fmt: skip
    assert samples.var(axis=0).mean() == pytest.approx(4.0, rel=0.05)  # stationary
    lag1 = np.mean(samples[:, 1:] * samples[:, :-1]) / samples.var()
    assert lag1 == pytest.approx(math.exp(-5.0 * 0.1 / 10.0), abs=0.02)


def test_held_out_set_is_reproducible_inside_the_space_and_harder():
    space = qr.search_space()
    test = qr.held_out_scenarios(400, seed=5)
    again = qr.held_out_scenarios(400, seed=5)
    for name in qr.SCENARIO_NAMES:
        np.testing.assert_array_equal(test[name], again[name])
    for name, signal in space.inputs.items():
        assert test[name].shape == (400, space.times.size)
        lo, hi = signal.bounds
        assert test[name].min() >= lo
        assert test[name].max() <= hi
    nat = qr.naturalistic_scenarios(np.random.default_rng(5), 400)
    assert np.abs(test["wind"]).max(axis=1).mean() > np.abs(nat["wind"]).max(axis=1).mean()
    assert np.abs(test["updraft"]).max(axis=1).mean() > np.abs(nat["updraft"]).max(axis=1).mean()
    calm = qr.held_out_scenarios(400, seed=5, p_strong=0.0)  # the same draw, no rare event
    for name in ("x0", "z0"):
        np.testing.assert_array_equal(calm[name], nat[name])
    for name, signal in space.inputs.items():
        np.testing.assert_array_equal(calm[name], np.clip(nat[name], *signal.bounds))


def test_the_adversary_attacks_smooth_equal_step_and_free_step_winds_of_one_box():
    smooth, stepped, free = qr.adversary_spaces()
    assert smooth.inputs == qr.search_space().inputs
    for name, signal in smooth.inputs.items():
        assert stepped.inputs[name].interpolation == "constant"
        assert free.inputs[name].control_points == 2 * signal.control_points
        assert free.inputs[name].min_dwell == pytest.approx(5.0 / 64)
        assert stepped.inputs[name].bounds == free.inputs[name].bounds == signal.bounds
    assert smooth.initial == stepped.initial == free.initial
    np.testing.assert_array_equal(free.times, smooth.times)


def test_the_reference_controller_holds_station_on_the_whole_space():
    """A witness that the spec holds on the search space (a certificate is reachable).

    Its LQR gain makes the linearised step stable; on 200 uniform draws of the space and
    under constant full wind and downdraft it never leaves the box.
    """
    policy = qr.reference_controller()
    ad, bd = qr.linearised()
    gain = np.stack([policy(np.eye(7)[i] * 1e-4)[0] / 1e-4 for i in range(5)], axis=1)
    closed = ad + bd @ (gain / qr.OBS_SCALE)
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0
    report = frarl.evaluate_policy(
        policy, "frarl/Quadrotor-v0", str(qr.SPEC_PATH), qr.search_space(), n=200, seed=3
    )
    assert report["violation_rate"] == 0.0
    assert report["min_robustness"] > 0.3
    for wind in (-12.0, 12.0):
        env = qr.QuadrotorEnv()
        obs, _ = env.reset(options={"scenario": scenario(x0=0.2, wind=wind, updraft=-3.0)})
        for _ in range(qr.STEPS):
            obs, _, _, _, info = env.step(policy(obs)[0])
            assert abs(info["signals"]["x"]) < 0.7
            assert abs(info["signals"]["z"]) < 0.1


def test_frarl_train_runs_the_shipped_config(tmp_path):
    config = yaml.safe_load(qr.CONFIG_PATH.read_text(encoding="utf-8"))
    config.update(total_steps=640, warmup_steps=128, seed=1)
    config["ppo"].update(n_steps=64, batch_size=64, n_epochs=1)
    config["env"]["n_envs"] = 2
    config["falsification"].update(
        spec=str(qr.SPEC_PATH), every_iterations=1, n_scenarios=2, budget=20, max_runs=1
    )
    config["evaluation"] = {"every_steps": 256, "n_scenarios": 4}
    config["checkpoint"] = {"every_steps": 0}
    path = tmp_path / "qr.yaml"
    path.write_text(yaml.safe_dump(config), encoding="utf-8")
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    rows = (tmp_path / "run" / "falsification_log.csv").read_text().splitlines()
    methods = [row.split(",")[2] for row in rows[1:]]
    assert methods[:3] == ["cross-entropy", "cma", "uniform"]  # the portfolio, in turn


def test_the_shipped_config_space_is_the_modules_search_space():
    config = yaml.safe_load(qr.CONFIG_PATH.read_text(encoding="utf-8"))
    space = config["falsification"]["space"]
    module = qr.search_space()
    assert {k: tuple(v) for k, v in space["initial"].items()} == module.initial
    for name, signal in module.inputs.items():
        assert tuple(space["inputs"][name]["bounds"]) == signal.bounds
        assert space["inputs"][name]["control_points"] == signal.control_points
    times = np.arange(round(space["horizon"] / space["dt"]) + 1) * space["dt"]
    np.testing.assert_allclose(module.times, times, atol=1e-12)
