"""Issue 11: what an SB3 user passes at once works with the ``rl`` extra installed."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

from frarl.car_following.envs.car_following import CarFollowingEnv
from frarl.car_following.scenarios import ScenarioSet
from mtlfalsify.resources import REPOSITORY_ROOT


def test_the_extras_name_what_sb3_and_the_tests_need():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    extras = tomllib.loads((REPOSITORY_ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    names = {extra: {r.split(">")[0].split("[")[0] for r in reqs} for extra, reqs in extras.items()}
    assert {"tqdm", "rich", "tensorboard"} <= names["rl"]
    assert "ray" in names["test"]
    assert "sb3-contrib" in names["test"]  # RecurrentPPO in FRARL's closed loop (issue 25)
    assert "setuptools" in names["test"]  # tests/test_wheel.py builds without isolation


def test_progress_bar_and_tensorboard_log(tmp_path, capsys):
    from stable_baselines3 import PPO

    env = CarFollowingEnv("ba", ScenarioSet(np.zeros((1, 500)), [20.0], [30.0]))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, tensorboard_log=str(tmp_path))
    with warnings.catch_warnings():  # tqdm.rich says it is experimental
        warnings.simplefilter("ignore")
        model.learn(64, progress_bar=True)
    assert list(tmp_path.glob("PPO_1/events.out.tfevents.*"))
    assert "tqdm" in sys.modules
