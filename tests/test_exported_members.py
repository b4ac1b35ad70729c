"""mtlfalsify.__all__ is sorted (ruff's isort-style order) and lists every public member."""

from __future__ import annotations

import types

import mtlfalsify
from mtlfalsify import errors


def isort_style(name: str) -> tuple[int, str]:
    """ruff RUF022's order: CONSTANTS, then Classes, then everything else, each alphabetical."""
    if name.isupper():
        return (0, name)
    return (1, name) if name[:1].isupper() else (2, name)


def test_all_is_sorted():
    assert mtlfalsify.__all__ == sorted(mtlfalsify.__all__, key=isort_style)


def test_all_lists_every_public_member_and_nothing_else():
    eager = {
        name
        for name, value in vars(mtlfalsify).items()
        if (not name.startswith("_") or name == "__version__")
        and not isinstance(value, types.ModuleType)
        and name not in mtlfalsify._LAZY_MEMBERS
    }
    assert set(mtlfalsify.__all__) == eager | set(mtlfalsify._LAZY_MEMBERS)
    assert len(set(mtlfalsify.__all__)) == len(mtlfalsify.__all__)


def test_lazy_members_resolve_to_the_falsification_api():
    from mtlfalsify.falsify import FalsificationResult, InputSignal, SearchSpace, run

    assert mtlfalsify.SearchSpace is SearchSpace
    assert mtlfalsify.InputSignal is InputSignal
    assert mtlfalsify.FalsificationResult is FalsificationResult
    assert callable(mtlfalsify.falsify)
    assert run.falsify.__doc__
    assert set(mtlfalsify._LAZY_MEMBERS) <= set(dir(mtlfalsify))


def test_every_error_class_is_exported():
    error_classes = {
        name
        for name, value in vars(errors).items()
        if isinstance(value, type) and issubclass(value, errors.MtlError)
    }
    assert error_classes <= set(mtlfalsify.__all__)
