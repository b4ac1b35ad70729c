"""A portfolio adversary: several falsifiers attacking the policy, one schedule over them.

A policy hardened against one falsifier fits that falsifier (issue 26: CMA-ES broke policies
hardened against cross-entropy). :class:`frarl.FrarlCallback` takes ``method=[...]``, a list
of registry names, each optionally with its own options (``{"name": "cma", "options": {...}}``),
and a ``schedule`` saying which of them attack at each round:

- ``"round-robin"``: one falsifier per round, in turn; with S search spaces (attacked in
  turn, round r on space ``r % S``) a falsifier attacks every space before the next one
  takes over: round r uses member ``(r // S) % k``, so the k x S (falsifier, space) pairs
  come in k x S rounds (``r % k`` would tie the members to the spaces when k and S share a
  factor: with 2 of each, one falsifier would only ever see one space);
- ``"bandit"``: one falsifier per round, chosen by Thompson sampling on "found a verified
  counterexample this round" (a Beta(1 + wins, 1 + losses) draw per member, the largest
  wins, ties to the first); the draw's generator is ``default_rng([seed, round])``, so the
  choices are a function of the seed, the round and the counts alone: deterministic, and
  resumable from :meth:`Portfolio.state_dict` or by replaying the falsification log
  (:meth:`Portfolio.replay`);
- ``"all"``: every falsifier every round, each with its whole budget (``max_runs`` runs of
  ``budget`` simulations, up to ``n_scenarios`` counterexamples each): the round then costs
  k times a single falsifier's, and each member's clean result means what it means alone.

The certificate (``certify_rounds``) needs every (member, space) pair clean *within the
current clean streak*: ``certify_rounds`` consecutive rounds without a verified
counterexample, in which each member has attacked each space at least once. A counterexample
from any member ends the streak for all. Round-robin thus certifies after
``max(certify_rounds, k S)`` clean rounds, ``"all"`` after ``max(certify_rounds, S)``; the
bandit, once the streak is long enough that only the pairs not yet clean in it stand between
it and the certificate, sends each round to the first member not yet clean on that round's
space, in portfolio order.

>>> p = Portfolio(members(["uniform", {"name": "cross-entropy", "options": {"samples": 20}}]))
>>> [p.members[i].name for i in p.choose(0)], [p.members[i].name for i in p.choose(1)]
(['uniform'], ['cross-entropy'])
>>> two = Portfolio(p.members, spaces=2)
>>> [(two.members[two.choose(r)[0]].name, two.space(r)) for r in range(4)]
[('uniform', 0), ('uniform', 1), ('cross-entropy', 0), ('cross-entropy', 1)]
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from mtlfalsify.errors import ConfigError, UnknownNameError

#: How a portfolio picks the falsifiers of a round (module docstring).
SCHEDULES = ("round-robin", "bandit", "all")


@dataclasses.dataclass(frozen=True)
class Member:
    """One falsifier of a portfolio.

    Attributes:
        name: Its registry name (:func:`mtlfalsify.falsify.registry.get_falsifier`).
        options: Its constructor options (None: its defaults).
    """

    name: str
    options: dict[str, Any] | None = None


def members(
    method: Any, options: Mapping[str, Any] | None = None, *, lookup: bool = True
) -> list[Member]:
    """The falsifiers that ``method`` names: one name, or a list of names and mappings.

    Implements the reading of ``FrarlCallback(method=...)`` and of ``falsification.methods``:
    a string is one falsifier with ``options``; a list holds strings (a falsifier with its
    defaults) and mappings ``{"name": ..., "options": {...}}``. With ``lookup``, every name is
    looked up in the registry (a typo is refused with the closest name); without, that is left
    to :func:`mtlfalsify.falsify.prepare_falsifier` (the callback's check at step 0).

    >>> [m.name for m in members(["cma", {"name": "uniform"}])]
    ['cma', 'uniform']

    Raises:
        ConfigError: An empty list, an entry that is neither a name nor such a mapping, a
            falsifier named twice, or ``options`` given with a list (each entry carries its
            own); an unknown name (with a did-you-mean) also raises ConfigError here, naming
            its entry.
    """
    from mtlfalsify.falsify.registry import get_falsifier

    if isinstance(method, str):
        entries: list[Any] = [{"name": method, "options": options}]
        keys = ["method"]
    elif isinstance(method, Sequence) and not isinstance(method, bytes):
        if options:
            raise ConfigError(
                "options apply to a single method; give each falsifier of a portfolio its own: "
                'method=["cross-entropy", {"name": "cma", "options": {...}}]'
            )
        entries = list(method)
        keys = [f"method[{i}]" for i in range(len(entries))]
        if not entries:
            raise ConfigError(
                "method is an empty list: a portfolio needs at least one falsifier (e.g. "
                '["cross-entropy", "cma"])'
            )
    else:
        raise ConfigError(
            f"method must be a falsifier name or a list of them, got {type(method).__name__}"
        )
    out: list[Member] = []
    for key, entry in zip(keys, entries, strict=True):
        if isinstance(entry, str):
            entry = {"name": entry}
        extra = (
            sorted(map(str, set(entry) - {"name", "options"})) if isinstance(entry, Mapping) else []
        )
        if extra:
            raise ConfigError(f"{key} has unknown keys {extra} (allowed: name, options)")
        if not isinstance(entry, Mapping) or not isinstance(entry.get("name"), str):
            raise ConfigError(
                f"{key} must be a falsifier name or a mapping with name and options, got "
                f"{entry!r:.80}"
            )
        opts = entry.get("options")
        if opts is not None and not isinstance(opts, Mapping):
            raise ConfigError(f"{key}.options must be a mapping, got {type(opts).__name__}")
        try:
            if lookup:
                get_falsifier(entry["name"])
        except UnknownNameError as error:
            raise ConfigError(f"{key}: {error}") from None
        if any(m.name == entry["name"] for m in out):
            raise ConfigError(
                f"{key}: falsifier '{entry['name']}' is in the portfolio twice; give each once"
            )
        out.append(Member(entry["name"], None if opts is None else dict(opts)))
    return out


class Portfolio:
    """The schedule of a portfolio adversary and what it has learnt (module docstring).

    Args:
        falsifiers: The members (:func:`members`).
        schedule: ``"round-robin"``, ``"bandit"`` or ``"all"``.
        seed: Seeds the bandit's draws (round r draws from ``default_rng([seed, r])``).
        certify_rounds: The certificate's clean rounds (0: off), for the bandit's sweep of the
            pairs not yet clean in the streak.
        spaces: How many search spaces the rounds attack in turn (round r: space ``r % S``).

    Attributes:
        pulls: Rounds each member attacked.
        wins: Of those, rounds in which it found a verified counterexample.
        clean: (member, space) pairs that came back clean within the current clean streak.
    """

    def __init__(
        self,
        falsifiers: Sequence[Member],
        schedule: str = "round-robin",
        *,
        seed: int = 0,
        certify_rounds: int = 0,
        spaces: int = 1,
    ) -> None:
        if schedule not in SCHEDULES:
            from mtlfalsify.errors import did_you_mean

            raise ConfigError(
                f"schedule is {schedule!r}{did_you_mean(str(schedule), SCHEDULES)} "
                f"(allowed: {', '.join(SCHEDULES)})"
            )
        if not falsifiers:
            raise ConfigError("a portfolio needs at least one falsifier")
        if spaces < 1:
            raise ConfigError(f"a portfolio attacks at least one search space, got {spaces}")
        self.members = list(falsifiers)
        self.schedule, self.seed, self.certify_rounds = schedule, seed, certify_rounds
        self.spaces = spaces
        k = len(self.members)
        self.pulls, self.wins = [0] * k, [0] * k
        self.clean: set[tuple[int, int]] = set()

    @property
    def names(self) -> list[str]:
        """The members' names, in portfolio order."""
        return [m.name for m in self.members]

    def space(self, round_index: int) -> int:
        """The search space (index) that round ``round_index`` (0-based) attacks: ``r % S``."""
        return round_index % self.spaces

    def choose(self, round_index: int, clean_rounds: int = 0) -> list[int]:
        """The members (indices) that attack at round ``round_index`` (0-based).

        ``clean_rounds`` is the clean streak before this round (the bandit's certificate
        sweep, module docstring).
        """
        k = len(self.members)
        if self.schedule == "all":
            return list(range(k))
        if self.schedule == "round-robin":
            return [(round_index // self.spaces) % k]
        space = self.space(round_index)
        missing = k * self.spaces - len(self.clean)
        here = [i for i in range(k) if (i, space) not in self.clean]
        if self.certify_rounds and here and clean_rounds + missing >= self.certify_rounds:
            return [here[0]]
        rng = np.random.default_rng([self.seed, round_index])
        wins, pulls = np.asarray(self.wins), np.asarray(self.pulls)
        draws = rng.beta(1.0 + wins, 1.0 + pulls - wins)
        return [int(np.argmax(draws))]

    def record(self, results: Iterable[tuple[int, bool]], space: int = 0) -> None:
        """Learn from one round on ``space``: (member index, found a verified counterexample)."""
        results = list(results)
        for index, found in results:
            self.pulls[index] += 1
            self.wins[index] += int(found)
        if any(found for _, found in results):
            self.clean = set()
        else:
            self.clean.update((index, space) for index, _ in results)

    @property
    def covered(self) -> bool:
        """Whether every member has come back clean on every space within the clean streak."""
        return len(self.clean) == len(self.members) * self.spaces

    def state_dict(self) -> dict[str, Any]:
        """What resuming needs (plain JSON data): the counts and the streak's clean members."""
        return {
            "methods": self.names,
            "schedule": self.schedule,
            "pulls": list(self.pulls),
            "wins": list(self.wins),
            "clean": [[self.names[i], space] for i, space in sorted(self.clean)],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output.

        A state saved before the pairs (``clean`` a list of names) restores a name as clean on
        space 0 of a one-space portfolio; with several spaces its names are dropped, which can
        only delay the certificate, never fire it early.

        Raises:
            ConfigError: If it was saved for other falsifiers or another schedule.
        """
        if list(state.get("methods", ())) != self.names or state.get("schedule") != self.schedule:
            raise ConfigError(
                f"the saved portfolio state is for {state.get('schedule')} over "
                f"{list(state.get('methods', ()))}, this portfolio is {self.schedule} over "
                f"{self.names}"
            )
        self.pulls = [int(v) for v in state["pulls"]]
        self.wins = [int(v) for v in state["wins"]]
        self.clean = set()
        for entry in state["clean"]:
            if isinstance(entry, str):  # saved before the (member, space) pairs
                if self.spaces == 1:
                    self.clean.add((self.names.index(entry), 0))
                continue
            name, space = entry
            self.clean.add((self.names.index(name), int(space)))

    def replay(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Rebuild the state from falsification-log rows (``round``, ``method``, ``verified``).

        The log a run writes is what a resume keeps (cut at the checkpoint's step), and the
        state is a function of it: rows of one round are recorded together, on the round's
        ``space`` column (absent: space 0, as a one-space run logs it). Rows of a method not in
        the portfolio (a log written before the portfolio) count for no member but still end
        or extend the clean streak.

        Raises:
            ConfigError: If a row lacks ``round`` or ``verified``.
        """
        rounds: dict[str, list[tuple[int | None, bool]]] = {}
        spaces: dict[str, int] = {}
        for row in rows:
            try:
                key, found = str(row["round"]), int(float(row["verified"])) > 0
                spaces[key] = int(row.get("space") or 0)
            except (KeyError, ValueError) as exc:
                raise ConfigError(
                    f"a falsification log row has no round/verified/space: {exc}"
                ) from None
            method = row.get("method")
            index = self.names.index(method) if method in self.names else None
            rounds.setdefault(key, []).append((index, found))
        for key, results in rounds.items():
            known = [(i, f) for i, f in results if i is not None]
            if any(f for _, f in results) and not any(f for _, f in known):
                self.clean = set()
            self.record(known, spaces[key])
