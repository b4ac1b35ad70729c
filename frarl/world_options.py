"""The command-line options a World adds to ``frarl evaluate`` and ``frarl falsify``.

The core's commands know a run's policy, its scenario sets and its falsifier; what a client
tests besides (the car-following client: the other standstill world, the policy behind a
safety shield, a richer search space) is the client's to declare, as :class:`WorldOption`
data in a module that imports nothing heavy, named by
:data:`frarl.registration.WORLD_OPTIONS` (the parser is built before any run is read, so it
offers every client's options). The options given reach the run's World as a mapping
``{dest: value}`` (only those that differ from their default), and a World refuses one it
does not declare (:meth:`frarl.training.world.World.with_options`).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

from frarl.registration import WORLD_OPTIONS, load_entry_point
from mtlfalsify.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class WorldOption:
    """One option of one command, as ``argparse.add_argument(flag, **kwargs)`` takes it.

    Attributes:
        command: ``evaluate`` or ``falsify``.
        flag: The option, e.g. ``--shield``.
        owner: The runs that take it, for the refusal a run of another World gets (e.g.
            ``car-following runs (system: ba|acc)``).
        kwargs: ``add_argument``'s keywords (``choices``, ``action``, ``default``, ``help``).
    """

    command: str
    flag: str
    owner: str
    kwargs: Mapping[str, Any]

    @property
    def dest(self) -> str:
        """The name the value goes under (``--no-thing`` -> ``no_thing``), as argparse's."""
        return self.flag.lstrip("-").replace("-", "_")

    @property
    def default(self) -> Any:
        """The value when the option is not given (False for a ``store_true`` flag)."""
        if "default" in self.kwargs:
            return self.kwargs["default"]
        return False if self.kwargs.get("action") == "store_true" else None


def world_options(command: str | None = None) -> list[WorldOption]:
    """Every client's options (of ``command``, or of all commands), in declaration order.

    A client whose options module cannot be imported (not installed, or blocked) adds none.
    """
    found: list[WorldOption] = []
    for entry_point in WORLD_OPTIONS:
        try:
            options: Sequence[WorldOption] = load_entry_point(entry_point)
        except ImportError:
            continue
        found += [o for o in options if command in (None, o.command)]
    return found


def add_world_options(parser: argparse.ArgumentParser, command: str) -> None:
    """Add the options of ``command`` that some World declares to its parser."""
    for option in world_options(command):
        parser.add_argument(option.flag, **option.kwargs)


def given_options(args: argparse.Namespace, command: str) -> dict[str, Any]:
    """The World options of ``command`` that ``args`` gives a value other than the default."""
    return {
        o.dest: getattr(args, o.dest)
        for o in world_options(command)
        if getattr(args, o.dest) != o.default
    }


def refuse_options(declared: Sequence[WorldOption], options: Mapping[str, Any], run: str) -> None:
    """Raise for the first of ``options`` that ``declared`` lacks, naming who takes it.

    Another World's option at its default (``standstill=None``) is not given.

    Raises:
        ConfigError: ``--flag: a run on RUN does not take it (an option of OWNER)``, or the
            closest known name for a name no World declares.
    """
    ours = {o.dest for o in declared}
    known = {o.dest: o for o in world_options()}
    for name, value in options.items():
        if name in ours or (name in known and value == known[name].default):
            continue  # a World's own option, or another's left at its default
        if name in known:
            o = known[name]
            raise ConfigError(f"{o.flag}: a run on {run} does not take it (an option of {o.owner})")
        raise ConfigError(f"unknown option {name!r} for a run on {run} (it takes {sorted(ours)})")
