"""The car-following options of ``frarl evaluate`` / ``frarl falsify`` are the client's data.

The core's command line, post-training commands and World name no ``--standstill``,
``--shield`` or ``--space rich``: the car-following client declares them
(:mod:`frarl.car_following.cli_options`), and any client's options reach its World the same
way (:mod:`frarl.world_options`).
"""

from __future__ import annotations

import ast
import dataclasses
import re
import sys
import types
from pathlib import Path

import pytest

import frarl
from frarl import world_options
from frarl.cli import _build_parser
from frarl.training.config import config_from_dict
from frarl.training.world import World
from frarl.world_options import WorldOption, given_options, refuse_options
from mtlfalsify.errors import ConfigError

CORE = ["cli.py", "world_options.py", "training/post.py", "training/world.py"]
CORE += ["training/falsify_jobs.py"]
CAR_FOLLOWING_WORDS = ("shield", "standstill", "rich")


def code_words(path: Path) -> set[str]:
    """Identifiers, attribute and keyword names and string constants, docstrings left out."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    words = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            words.add(node.id)
        elif isinstance(node, ast.Attribute):
            words.add(node.attr)
        elif isinstance(node, ast.keyword | ast.arg) and (node.arg or ""):
            words.add(node.arg)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            words.add(node.value if id(node) not in docstrings else "")
    return words


@pytest.mark.parametrize("module", CORE)
def test_the_core_commands_name_no_car_following_option(module):
    words = code_words(Path(frarl.__file__).parent / module)
    named = sorted(w for w in words for c in CAR_FOLLOWING_WORDS if c in w.lower())
    assert named == []


def test_the_car_following_options_come_from_the_client():
    parser = _build_parser()
    args = parser.parse_args(["falsify", "RUN", "--space", "rich", "--shield"])
    assert given_options(args, "falsify") == {"space": "rich", "shield": True}
    args = parser.parse_args(["evaluate", "RUN", "--standstill", "hold"])
    assert given_options(args, "evaluate") == {"standstill": "hold"}
    assert given_options(parser.parse_args(["evaluate", "RUN"]), "evaluate") == {}


WINDY = (WorldOption("evaluate", "--wind", "windy runs", {"type": float}),)


class WindyWorld(World):
    cli_options = WINDY


def test_another_clients_option_reaches_its_world_and_no_other(monkeypatch):
    module = types.ModuleType("windy_client")
    module.OPTIONS = WINDY
    monkeypatch.setitem(sys.modules, "windy_client", module)
    monkeypatch.setattr(
        world_options, "WORLD_OPTIONS", (*world_options.WORLD_OPTIONS, "windy_client:OPTIONS")
    )
    args = _build_parser().parse_args(["evaluate", "RUN", "--wind", "2.5"])
    options = given_options(args, "evaluate")
    assert options == {"wind": 2.5}
    cfg = config_from_dict({"method": "ppo", "env": {"id": "frarl/Pendulum-v0"}})
    assert WindyWorld().with_options(cfg, options) is cfg
    with pytest.raises(
        ConfigError,
        match=r"^--wind: a run on env\.id frarl/Pendulum-v0 does not take it \(an option of "
        r"windy runs\)$",
    ):
        World().with_options(cfg, options)


def test_an_option_no_world_declares_is_refused_with_the_worlds_own():
    with pytest.raises(ConfigError, match=r"unknown option 'shild' for a run on X \(it takes"):
        refuse_options(WINDY, {"shild": True}, "X")
    refuse_options(WINDY, {"shield": False, "standstill": None}, "X")  # defaults: not given


@pytest.mark.parametrize("module", ["reporting.py", "cli.py", "training/world.py"])
def test_the_core_report_names_no_car_following_column(module):
    """Tables II/III, their metrics and Figs. 4/5's panels are frarl.car_following.report's;
    the metrics line ``frarl train`` / ``evaluate`` print is the World's (``metrics_line``)."""
    words = code_words(Path(frarl.__file__).parent / module)
    metrics = ("collision", "reverse", "safe_distance", "mean_reward")
    named = [w for w in words for c in metrics if c in w]
    assert sorted(named) == []
    assert not {"ba", "acc", "BA", "ACC"} & words


def car_following_keys() -> set[str]:
    """The keys the car-following client's config sections add to the core's, and its systems."""
    from frarl.car_following.training import config as client
    from frarl.training import config as core

    added = set()
    for ours, theirs in (
        (client.CarFollowingEnvConfig, core.EnvConfig),
        (client.CarFollowingRARLConfig, core.RARLConfig),
        (client.CarFollowingFalsificationConfig, core.FalsificationConfig),
    ):
        added |= {f.name for f in dataclasses.fields(ours)} - {
            f.name for f in dataclasses.fields(theirs)
        }
    return added | {"ba", "acc"}


def key_tokens(words: set[str]) -> set[str]:
    """The parts of every word between non-identifier characters (``env.standstill`` -> both)."""
    return {token for word in words for token in re.split(r"[^A-Za-z0-9_]+", word) if token}


CONFIG_CORE = ["training/config.py", "training/config_ranges.py"]


def test_the_car_following_keys_are_the_clients_own():
    assert {"standstill", "scenarios", "accel_bounds", "spaces", "interpolation"} <= (
        car_following_keys()
    )


@pytest.mark.parametrize("module", CONFIG_CORE)
def test_the_core_config_names_no_car_following_key(module):
    """Issue 25.10: the core's schema declares and checks none of the client's keys."""
    tokens = key_tokens(code_words(Path(frarl.__file__).parent / module))
    assert sorted(tokens & car_following_keys()) == []
