"""Falsifiers by name: built-ins plus plugins of the entry-point group ``mtlfalsify.falsifiers``.

A third-party package registers ``name = "package.module:Class"`` under
``[project.entry-points."mtlfalsify.falsifiers"]``; entry points are read on the first lookup
of a name that is not built in, and a built-in name always wins.

>>> type(make_falsifier("cross-entropy", {"samples": 20}, seed=3)).__name__
'CrossEntropy'
"""

from __future__ import annotations

import inspect
from importlib.metadata import entry_points
from typing import Any

from mtlfalsify.errors import ConfigError, UnknownNameError, did_you_mean
from mtlfalsify.falsify.base import Falsifier, Seed
from mtlfalsify.falsify.cross_entropy import CrossEntropy
from mtlfalsify.falsify.montecarlo import SimulatedAnnealing
from mtlfalsify.falsify.uniform import UniformRandom

ENTRY_POINT_GROUP = "mtlfalsify.falsifiers"
BUILTIN_FALSIFIERS: dict[str, type[Falsifier]] = {
    "uniform": UniformRandom,
    "montecarlo": SimulatedAnnealing,
    "cross-entropy": CrossEntropy,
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
    accepted = {
        p.name
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.kind is p.KEYWORD_ONLY
    } - {"seed"}
    for key in options:
        if key not in accepted:
            raise ConfigError(
                f"falsifier '{name}' has no option '{key}'{did_you_mean(key, accepted)} "
                f"(options: {', '.join(sorted(accepted))})"
            )
    return cls(**options, seed=seed)
