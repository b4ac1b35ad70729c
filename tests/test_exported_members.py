"""mtlfalsify.__all__ and frarl.__all__ are sorted (ruff's isort-style order) and list every
public member."""

from __future__ import annotations
import __future__

import importlib
import inspect
import re
import types

import frarl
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


# frarl, the same checks (issue 25 item 11): its __all__ is sorted, complete, importable, and
# every member in it is documented.


def _public_members(package):
    """The package's public names: eager (not modules) and lazy (its _LAZY_MEMBERS)."""
    eager = {
        name
        for name, value in vars(package).items()
        if (not name.startswith("_") or name == "__version__")
        and not isinstance(value, (types.ModuleType, __future__._Feature))
        and name not in package._LAZY_MEMBERS
    }
    return eager | set(package._LAZY_MEMBERS)


def test_frarl_all_is_sorted():
    assert frarl.__all__ == sorted(frarl.__all__, key=isort_style)


def test_frarl_all_lists_every_public_member_and_nothing_else():
    # frarl.rarl is a module, reached through __getattr__ like the lazy members
    assert set(frarl.__all__) == _public_members(frarl) | {"rarl"}
    assert len(set(frarl.__all__)) == len(frarl.__all__)


def test_frarl_members_named_in_its_docstring_are_exported():
    named = set(re.findall(r"``frarl\.(\w+)", frarl.__doc__))
    assert named, "the docstring names the library API"
    assert named <= set(frarl.__all__)


def test_every_frarl_member_imports_by_name():
    for name in frarl.__all__:
        exec(f"from frarl import {name}", {})


def test_frarl_lazy_members_resolve_to_their_modules():
    for name, module_name in frarl._LAZY_MEMBERS.items():
        assert getattr(frarl, name) is getattr(importlib.import_module(module_name), name)
    assert frarl.rarl is importlib.import_module("frarl.rarl")


def test_every_frarl_member_is_documented():
    source = inspect.getsource(frarl)
    for name in frarl.__all__:
        value = getattr(frarl, name)
        if name == "__version__":
            continue
        if isinstance(value, (types.ModuleType, type, types.FunctionType)):
            assert inspect.getdoc(value), f"frarl.{name} has no docstring"
        else:  # a constant: a Sphinx "#:" comment on the line above its assignment
            assert re.search(rf"^#: .+\n{name}\b", source, re.MULTILINE), f"frarl.{name}"
