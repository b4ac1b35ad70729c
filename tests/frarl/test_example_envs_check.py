"""Issue 25 item 9: the example envs pass Gymnasium's and SB3's checkers; frarl ids in make_vec_env.

``frarl/Pendulum-v0`` and the ``Cart`` of docs/frarl_library.md (its code, read from the doc)
return ``terminated`` as a Python bool (SB3's ``check_env`` asserts ``isinstance(terminated,
bool)``; a numpy bool from comparing numpy floats fails it). Any warning of the checkers is an
error here (pytest's ``filterwarnings = error``).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env

import frarl

ROOT = Path(__file__).resolve().parents[2]


def doc_cart() -> type[gym.Env]:
    """The ``Cart`` class of docs/frarl_library.md, executed from the doc's first example."""
    text = (ROOT / "docs" / "frarl_library.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "class Cart" in b)
    code = block[: block.index("\nspec = ")]  # the imports and the class, not the training
    namespace: dict = {}
    exec(compile(code, "docs/frarl_library.md", "exec"), namespace)
    return namespace["Cart"]


def episode_flags(env: gym.Env, seed: int = 0) -> list[tuple[type, type]]:
    """The types of (terminated, truncated) over one episode with random actions."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    flags = []
    for _ in range(200):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert type(reward) is float
        flags.append((type(terminated), type(truncated)))
        if terminated or truncated:
            break
    return flags


@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make("frarl/Pendulum-v0").unwrapped,
        lambda: gym.make("frarl/SmoothPendulum-v0").unwrapped,
        lambda: doc_cart()(),
    ],
)
def test_example_envs_pass_both_checkers(make):
    env = make()
    skip_render = env.spec is None  # the doc's Cart is not registered and does not render
    gym_check_env(env, skip_render_check=skip_render)
    sb3_check_env(env, warn=True)
    assert set(episode_flags(env)) == {(bool, bool)}


def test_the_pendulum_terminates_with_a_python_bool_when_it_falls():
    env = gym.make("frarl/Pendulum-v0").unwrapped
    env.reset(seed=0, options={"scenario": {"theta0": 0.9, "gust": np.full(101, 4.5)}})
    for _ in range(100):
        *_, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated is True
    assert truncated is False


def test_make_vec_env_takes_a_frarl_id_after_import_frarl():
    assert "frarl/BA-v0" in gym.registry
    venv = make_vec_env("frarl/BA-v0", n_envs=2, seed=0)
    assert venv.reset().shape == (2, *venv.observation_space.shape)
    venv.close()
    assert frarl.ENV_IDS["frarl/BA-v0"] == "ba"


def test_make_vec_env_takes_frarl_colon_id_without_importing_frarl():
    code = (
        "import sys\n"
        "from stable_baselines3.common.env_util import make_vec_env\n"
        "assert 'frarl' not in sys.modules\n"
        "venv = make_vec_env('frarl:frarl/BA-v0', n_envs=2, seed=0)\n"
        "assert 'frarl' in sys.modules\n"
        "print(venv.reset().shape)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(2, 5)"


def test_the_pendulum_adversary_attacks_smooth_equal_step_and_free_step_gusts_of_one_box():
    """``pendulum.adversary_spaces``: the three families of the other domains, one box, and
    each a space the env and its spec accept (``check_scenario_env``)."""
    from frarl.examples import pendulum
    from mtlfalsify.spec import load

    smooth, stepped, free = pendulum.adversary_spaces()
    assert smooth.inputs == pendulum.search_space().inputs
    gust = smooth.inputs["gust"]
    assert stepped.inputs["gust"].interpolation == "constant"
    assert stepped.inputs["gust"].control_points == gust.control_points
    assert free.inputs["gust"].control_points == 2 * gust.control_points
    assert free.inputs["gust"].min_dwell == pytest.approx(5.0 / 48)
    assert stepped.inputs["gust"].bounds == free.inputs["gust"].bounds == gust.bounds
    assert smooth.initial == stepped.initial == free.initial
    np.testing.assert_array_equal(free.times, smooth.times)
    spec = load(str(pendulum.SPEC_PATH))
    frarl.check_scenario_env("frarl/Pendulum-v0", [smooth, stepped, free], spec)


@pytest.mark.parametrize(
    ("env_id", "weight"), [("frarl/Pendulum-v0", 0.0), ("frarl/SmoothPendulum-v0", 0.025)]
)
def test_the_pendulum_reward_by_hand_and_the_smooth_one_pricing_the_command_change(env_id, weight):
    """``1 - theta^2 - 0.1 omega^2 - 0.001 u^2 - w (u - u_prev)^2``, by hand over two steps
    (u = 0.5 from rest, then -0.5: changes 0.5 and -1), semi-implicit Euler in calm air."""
    env = gym.make(env_id).unwrapped
    assert env.rate_penalty == weight
    env.reset(seed=0, options={"scenario": {"theta0": 0.1, "gust": np.zeros(101)}})
    theta, omega = 0.1, 0.0
    for u, change in ((0.5, 0.5), (-0.5, -1.0)):
        _, reward, *_ = env.step(np.array([u], dtype=np.float32))
        omega += 0.05 * (10.0 * np.sin(theta) + 6.0 * u - 0.1 * omega)
        theta += 0.05 * omega
        expected = 1.0 - theta**2 - 0.1 * omega**2 - 0.001 * u**2 - weight * change**2
        assert reward == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "0.1"])
def test_a_negative_or_non_finite_rate_penalty_is_a_config_error(bad):
    from frarl.examples import pendulum
    from mtlfalsify.errors import ConfigError

    with pytest.raises(ConfigError, match="rate_penalty must be a finite number >= 0"):
        pendulum.GustyPendulumEnv(rate_penalty=bad)
