"""Issue 11, SB3 conventions: make_vec_env with SB3's render_mode, rgb/human frames, a model
as the closed loop's policy."""

from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.envs.closed_loop import ClosedLoopSystem
from frarl.car_following.envs.render import CAR_ROWS, EGO, LEADER, draw_frame
from frarl.car_following.scenarios import ScenarioSet

SCENARIO = ScenarioSet(np.zeros((1, 500)), [20.0], [30.0])


def test_make_vec_env_passes_sb3s_render_mode():
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("frarl/BA-v0", n_envs=4, env_kwargs={"scenarios": SCENARIO})
    assert venv.num_envs == 4
    assert venv.render_mode == "rgb_array"  # what SB3 asked each env for
    venv.reset()
    venv.step(np.zeros((4, 1), dtype=np.float32))
    frames = venv.get_images()
    assert len(frames) == 4
    assert all(f.shape == (64, 256, 3) and f.dtype == np.uint8 for f in frames)
    venv.close()


def test_the_frame_shows_both_cars_where_they_are():
    frame = draw_frame(10.0, 40.0, 20.0)  # ego front at 10 m, leader rear at 40 m, s_safe 20
    row = frame[CAR_ROWS.start + 2]
    scale = 256 / 100  # the view starts 10 m behind the ego's front bumper
    ego_px = int(10 * scale) - 2  # just behind the ego's front bumper
    lead_px = int(40 * scale) + 2  # just past the leader's rear bumper
    assert tuple(row[ego_px]) == EGO
    assert tuple(row[lead_px]) == LEADER
    assert tuple(row[int(30 * scale)]) not in (EGO, LEADER)  # the gap between them is road
    far = draw_frame(10.0, 500.0, 20.0)  # leader out of view: a mark at the right edge
    assert tuple(far[CAR_ROWS.start + 2, -1]) == LEADER


def test_rgb_array_follows_the_episode():
    env = CarFollowingEnv("ba", SCENARIO, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(25):
        env.step(np.array([1.0], dtype=np.float32))  # full throttle: the ego closes in
    later = env.render()
    assert first.shape == later.shape == (64, 256, 3)
    assert not np.array_equal(first, later)


def test_human_mode_draws_without_a_display():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    env = CarFollowingEnv("ba", SCENARIO, render_mode="human")
    env.reset(seed=0)
    env.step(np.array([0.0], dtype=np.float32))
    assert env.render() is None
    env.close()
    env.close()  # twice is harmless


def test_unknown_render_mode_lists_the_known_ones():
    from mtlfalsify.errors import ConfigError

    with pytest.raises(ConfigError, match="known: ansi, rgb_array, human"):
        CarFollowingEnv("ba", SCENARIO, render_mode="video")


def test_closed_loop_system_accepts_an_sb3_model():
    from stable_baselines3 import PPO

    from frarl.policy import deterministic_policy

    model = PPO("MlpPolicy", CarFollowingEnv("ba", SCENARIO), n_steps=64, batch_size=64, seed=0)
    times = np.arange(50) * 0.04
    x0 = {"v_lead0": np.array([20.0, 25.0]), "gap_offset": np.array([5.0, 10.0])}
    inputs = {"a_lead": np.zeros((2, 50))}
    with_model = ClosedLoopSystem("ba", model).simulate(x0, inputs, times)
    with_policy = ClosedLoopSystem("ba", deterministic_policy(model)).simulate(x0, inputs, times)
    for name in with_policy.names:
        np.testing.assert_array_equal(with_model[name], with_policy[name])
