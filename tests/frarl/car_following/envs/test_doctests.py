from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "frarl.car_following.envs.car_following",
    "frarl.car_following.envs.rollout",
    "frarl.car_following.envs.vec_env",
    "frarl.car_following.scenarios.base",
    "frarl.car_following.scenarios.random",
    "frarl.car_following.scenarios.synthetic",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
