"""The installed package: metadata, console script, package data, quick start and CI entry."""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.resources
import re
import types
from pathlib import Path

import pytest

import mtlfalsify
from mtlfalsify.cli import main
from mtlfalsify.resources import REPOSITORY_ROOT, shipped_spec


def test_installed_version_matches_the_package():
    assert importlib.metadata.version("mtlfalsify") == mtlfalsify.__version__


def test_console_script_points_at_cli_main():
    (script,) = [
        entry
        for entry in importlib.metadata.entry_points(group="console_scripts")
        if entry.name == "mtlfalsify"
    ]
    assert script.value == "mtlfalsify.cli:main"
    assert script.load() is main


def test_grammar_is_package_data():
    grammar = importlib.resources.files("mtlfalsify.syntax") / "grammars" / "mtl.lark"
    assert grammar.is_file()
    assert "spec_decl" in grammar.read_text()


def test_shipped_specs_are_found():
    assert shipped_spec("frarl/ba.mtl").is_file()
    assert shipped_spec("frarl/acc.mtl").is_file()


def test_test_extra_has_the_oracles():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    project = tomllib.loads((REPOSITORY_ROOT / "pyproject.toml").read_text())["project"]
    test_extra = {
        re.split(r"[<>=\[ ]", requirement)[0]
        for requirement in project["optional-dependencies"]["test"]
    }
    assert {"pytest", "hypothesis", "rtamt"} <= test_extra


def test_the_packages_are_marked_typed():
    """PEP 561 (issue 25 item 11): py.typed in both packages; tests/test_wheel.py checks the
    wheel ships them."""
    for package in ("mtlfalsify", "frarl"):
        assert (importlib.resources.files(package) / "py.typed").is_file(), package


def test_the_type_check_covers_the_public_surface():
    """Issue 25 item 11: mypy (strict, [tool.mypy]) checks every module that defines a member of
    the packages' __all__, and the test extra installs mypy for make typecheck."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    pyproject = tomllib.loads((REPOSITORY_ROOT / "pyproject.toml").read_text())
    config = pyproject["tool"]["mypy"]
    assert config["strict"] is True
    checked = set(config["files"])
    for path in checked:
        assert (REPOSITORY_ROOT / path).is_file(), path
    defining = set()
    for package_name in ("mtlfalsify", "mtlfalsify.falsify", "mtlfalsify.online", "frarl"):
        package = importlib.import_module(package_name)
        defining.add(package.__name__)
        for name in package.__all__:
            value = getattr(package, name)
            defining.add(getattr(value, "__module__", None) or package.__name__)
            if isinstance(value, types.ModuleType):
                defining.add(value.__name__)
    for module_name in defining:
        module = importlib.import_module(module_name)
        path = Path(module.__file__).relative_to(REPOSITORY_ROOT).as_posix()
        assert path in checked, f"{module_name} ({path}) is not type-checked"
    test_extra = {
        re.split(r"[<>=\[ ]", requirement)[0]
        for requirement in pyproject["project"]["optional-dependencies"]["test"]
    }
    assert "mypy" in test_extra


def test_readme_quick_start_is_the_two_make_commands():
    readme = (REPOSITORY_ROOT / "README.md").read_text()
    quick_start = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"^\s*(make \S+)\s*$", quick_start, flags=re.MULTILINE)
    assert commands == ["make demo", "make test"]


def test_ci_runs_the_readme_test_command_then_the_linter():
    lines = (REPOSITORY_ROOT / ".ci" / "run").read_text().splitlines()
    commands = [line for line in lines if line and not line.startswith(("#", "set ", "cd "))]
    assert commands == ["make test", "make lint"]
    makefile = (REPOSITORY_ROOT / "Makefile").read_text()
    # make lint runs the type check first (issue 25 item 11), then the linter and formatter
    lint = makefile.split("\nlint: setup typecheck\n", 1)[1].split("\n\n", 1)[0]
    assert lint.split("\n") == ["\t$(BIN)/ruff check .", "\t$(BIN)/ruff format --check ."]
    typecheck = makefile.split("\ntypecheck: setup\n", 1)[1].split("\n\n", 1)[0]
    assert typecheck == "\t$(BIN)/python -m mypy"
    # torch goes in first, pinned, so that nothing later pulls another build
    setup = makefile.split("$(VENV)/.installed:", 1)[1]
    assert setup.index("torch==2.13.0") < setup.index("-e '.[")
    assert re.search(r"^demo: setup\n\t\$\(BIN\)/python -m [\w.]+\.demo$", makefile, re.MULTILINE)


def test_readme_links_point_at_existing_files():
    readme = (REPOSITORY_ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)#]+)\)", readme)
    assert links, "the README links its docs"
    for link in links:
        assert (REPOSITORY_ROOT / link).is_file(), link
