import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    "module_name",
    [
        "mtlfalsify.falsify.adapters",
        "mtlfalsify.falsify.base",
        "mtlfalsify.falsify.registry",
        "mtlfalsify.falsify.run",
        "mtlfalsify.falsify.space",
        "mtlfalsify.systems",
    ],
)
def test_docstring_examples_run(module_name):
    outcome = doctest.testmod(importlib.import_module(module_name))
    assert outcome.attempted > 0
    assert outcome.failed == 0
