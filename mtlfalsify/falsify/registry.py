"""Falsifiers by name: built-ins plus plugins of the entry-point group ``mtlfalsify.falsifiers``.

A third-party package registers ``name = "package.module:Class"`` under
``[project.entry-points."mtlfalsify.falsifiers"]``; entry points are read on the first lookup
of a name that is not built in, and a built-in name always wins.

>>> type(make_falsifier("cross-entropy", {"samples": 20}, seed=3)).__name__
'CrossEntropy'
>>> parse_method("cma:boundary=transform,patience=0")
('cma', {'boundary': 'transform', 'patience': 0})
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Iterable
from importlib.metadata import entry_points
from typing import Any

from mtlfalsify.errors import ConfigError, UnknownNameError, did_you_mean
from mtlfalsify.falsify.base import Falsifier, Seed
from mtlfalsify.falsify.cross_entropy import CrossEntropy
from mtlfalsify.falsify.gradient import GradientDescent
from mtlfalsify.falsify.montecarlo import SimulatedAnnealing
from mtlfalsify.falsify.uniform import UniformRandom

ENTRY_POINT_GROUP = "mtlfalsify.falsifiers"
BUILTIN_FALSIFIERS: dict[str, type[Falsifier]] = {
    "uniform": UniformRandom,
    "montecarlo": SimulatedAnnealing,
    "cross-entropy": CrossEntropy,
    "gradient": GradientDescent,
}


def available_falsifiers() -> list[str]:
    """Every known name: built-ins first, then plugins, sorted within each."""
    plugins = sorted(
        {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)} - set(BUILTIN_FALSIFIERS)
    )
    return sorted(BUILTIN_FALSIFIERS) + plugins


def get_falsifier(name: str) -> type[Falsifier]:
    """The falsifier class registered as ``name``.

    Raises:
        UnknownNameError: No such name (the message suggests the closest one).
        ConfigError: A plugin fails to load or is not a :class:`Falsifier` subclass.
    """
    if name in BUILTIN_FALSIFIERS:
        return BUILTIN_FALSIFIERS[name]
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            try:
                cls = ep.load()
            except Exception as exc:  # a broken plugin is the user's environment, not our bug
                raise ConfigError(
                    f"falsifier plugin '{name}' ({ep.value}) failed to load: {exc}"
                ) from None
            if not (isinstance(cls, type) and issubclass(cls, Falsifier)):
                raise ConfigError(
                    f"falsifier plugin '{name}' ({ep.value}) is not a Falsifier subclass"
                )
            return cls
    raise UnknownNameError("falsifier", name, available_falsifiers())


def make_falsifier(
    name: str, options: dict[str, Any] | None = None, *, seed: Seed = 0
) -> Falsifier:
    """Construct falsifier ``name`` with keyword ``options`` and ``seed``.

    Raises:
        UnknownNameError: Unknown falsifier name.
        ConfigError: An option the falsifier does not take (with a suggestion).
    """
    cls = get_falsifier(name)
    options = dict(options or {})
    parameters = {
        p.name: p
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.kind is p.KEYWORD_ONLY and p.name != "seed"
    }
    for key, value in options.items():
        if key not in parameters:
            raise ConfigError(
                f"falsifier '{name}' has no option '{key}'{did_you_mean(key, parameters)} "
                f"(options: {', '.join(sorted(parameters))})"
            )
        _check_option_type(name, key, value, parameters[key].default)
    return cls(**options, seed=seed)


def parse_options(items: Iterable[str], *, flag: str = "--option") -> dict[str, Any]:
    """``KEY=VALUE`` items as falsifier options: a value is read as JSON, else kept as text.

    ``samples=20`` gives 20, ``truncate=true`` True, ``members=["cma","uniform"]`` a list and
    ``family=gaussian`` the string ``"gaussian"``.

    Raises:
        ConfigError: An item without ``=`` or without a key (``flag`` names where it came from).
    """
    options: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} needs KEY=VALUE, got '{item}'")
        try:
            options[key] = json.loads(text)
        except json.JSONDecodeError:
            options[key] = text
    return options


def parse_method(text: str) -> tuple[str, dict[str, Any]]:
    """``"name"`` or ``"name:key=value,..."`` as ``(name, options)`` (:func:`parse_options`).

    How the falsification benchmark's ``--methods`` and the ``portfolio`` falsifier's
    ``members`` spell a falsifier with options. A value cannot hold a comma.

    Raises:
        ConfigError: An empty name, or an option item that is not ``KEY=VALUE``.
    """
    name, _, items = text.partition(":")
    if not name:
        raise ConfigError(f"'{text}' names no falsifier (expected name or name:key=value,...)")
    return name, parse_options(items.split(","), flag=f"'{text}'") if items else {}


def _check_option_type(name: str, key: str, value: Any, default: Any) -> None:
    """Reject an option whose type differs from its default's (``truncate=maybe``).

    bool, int, float and str defaults fix the type (an int is a valid float); other defaults
    (None, objects) leave the check to the falsifier.

    Raises:
        ConfigError: The value has the wrong type.
    """
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok, kind = isinstance(value, (int, float)) and not isinstance(value, bool), "a number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    else:
        return
    if not ok:
        raise ConfigError(f"falsifier '{name}': option '{key}' must be {kind}, got {value!r}")
