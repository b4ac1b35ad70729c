from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "frarl.envs.car_following",
    "frarl.envs.rollout",
    "frarl.envs.vec_env",
    "frarl.scenarios.base",
    "frarl.scenarios.random",
    "frarl.scenarios.synthetic",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
