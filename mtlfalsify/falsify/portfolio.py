"""A portfolio of falsifiers in one budget, each round given to one of them by a greedy bandit.

No single falsifier is best everywhere: CMA-ES (``cma``) adapts a search distribution fast
where the robustness slopes toward a counterexample (ARCH-COMP CC4, CCx), the cross-entropy
method (``cross-entropy``) keeps sampling the whole box, faces included, where the robustness
is flat until violated (AT51). ``Portfolio`` runs its ``members`` (registry names, each
optionally with options: ``"cma:boundary=transform,patience=0"``) side by side over the same
unit box. Every member keeps its own state; a round belongs to one member, which asks its
batch and is told the robustness of its own points only.

**Which member plays.** Let ``n_i`` be the simulations member ``i`` has been told so far,
``N = sum_i n_i``, and its level

    q_i = min over member i's rounds r of Q_quantile(rho_r),

the least, over its rounds so far, of the ``quantile`` (default 0.2) of a round's robustness
(clipped to +-1e12): the lowest fifth of what its search distribution has proposed, at its
best. The next round goes to

1. the member with the smallest ``n_i`` among those with ``n_i < max(warmup, floor * N)``
   (first in portfolio order on ties): every member in turn until each has had ``warmup``
   simulations (default 50: one round of cross-entropy, five of CMA-ES), and afterwards
   whenever its share of the simulations falls below ``floor`` (default 0.05), so no member
   starves;
2. otherwise the member with the least ``q_i``, the first in portfolio order on ties.

The quantile, not the least value, ranks the members: the least robustness of a round is one
lucky sample (on ARCH-COMP CC4, one round of cross-entropy that held a point at 0.5 while
CMA-ES's generations were still at 1.8 kept a rule that ranked by gains of the least value on
cross-entropy for 400 simulations), while the lowest fifth moves only when the distribution
does: CMA-ES's generations concentrate, so it takes the rounds on CC4 and CCx. The least over
the rounds, not the latest round, because a member's restart (cma's ``patience``,
cross-entropy's) draws wide again: ranked by its latest round, CMA-ES lost CC4's rounds to
cross-entropy at every restart and kept only its floor.
Where the robustness is flat (AT51: 0.5 on nearly every input) every ``q_i`` ties and the
rounds go to the first member, ``cross-entropy`` by default, whose flat rounds are built for
that case (:mod:`~mtlfalsify.falsify.cross_entropy`), the others keeping their floor.

Member ``i`` is reset with the ``i``-th of ``k`` integer seeds drawn from the portfolio's
generator, so the same seed gives the same proposals. The corner phase
(:mod:`~mtlfalsify.falsify.corners`) is run by :func:`~mtlfalsify.falsify.falsify` before the
portfolio's first round, as for any falsifier.

A uniform sampler and cross-entropy on the distance to (0.3, 0.3): after the warmup (50
simulations each) the cross-entropy method, whose samples concentrate, keeps the rounds.

>>> import numpy as np
>>> p = Portfolio(members=["uniform", "cross-entropy:samples=20"], seed=1)
>>> p.reset(dim=2)
>>> for _ in range(8):
...     points = p.ask(p.batch_size)
...     p.tell(points, np.linalg.norm(points - 0.3, axis=1))
>>> p.choices, p.spent
([0, 1, 1, 1, 1, 1, 1, 1], [50, 140])
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mtlfalsify.errors import ConfigError, UnknownNameError
from mtlfalsify.falsify.base import Falsifier, FloatArray, Seed, check_count, check_told
from mtlfalsify.falsify.external import finite

#: The members of a portfolio by default.
DEFAULT_MEMBERS = ("cross-entropy", "cma")


class Portfolio(Falsifier):
    """Several registered falsifiers sharing one budget, scheduled by a bandit (module docstring).

    Args:
        members: Registry names, each optionally with options after a colon
            (``"name:key=value,..."``, values read as JSON, else as strings); at least one, no
            two alike, none that needs gradients and no portfolio.
        quantile: The quantile of a round's robustness whose least over a member's rounds
            ranks it (the lower plays).
        warmup: Simulations each member gets, in turn, before the ranking.
        floor: The least share of the simulations a member gets, at most ``1 / k``.
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.

    Attributes:
        choices: The member (index) of every round told, in order (after :meth:`reset`).
        spent: Simulations told to each member.
        levels: Each member's level ``q_i`` (``inf`` before its first round).
    """

    name = "portfolio"

    def __init__(
        self,
        *,
        members: Sequence[str] = DEFAULT_MEMBERS,
        quantile: float = 0.2,
        warmup: int = 50,
        floor: float = 0.05,
        seed: Seed = 0,
    ) -> None:
        super().__init__(seed=seed)
        self.members = members
        self.quantile = quantile
        self.warmup = warmup
        self.floor = floor

    @property
    def batch_size(self) -> int:
        """The batch of the member whose round is next."""
        return self._falsifiers[self._next].batch_size

    def _start(self) -> None:
        self._falsifiers = build_members(self.members)
        k = len(self._falsifiers)
        if not (_is_number(self.quantile) and 0 <= self.quantile <= 1):
            raise ConfigError(f"portfolio: quantile must lie in [0, 1], got {self.quantile!r}")
        check_count("portfolio", "warmup", self.warmup, 0, 10**9)
        if not (_is_number(self.floor) and 0 <= self.floor <= 1 / k):
            raise ConfigError(
                f"portfolio: floor must lie in [0, 1/{k}] with {k} member(s), got {self.floor!r}"
            )
        seeds = self.rng.integers(2**63 - 1, size=k)
        for falsifier, seed in zip(self._falsifiers, seeds, strict=True):
            try:
                falsifier.reset(self.dim, int(seed))
            except ConfigError as error:
                raise ConfigError(f"portfolio: member '{falsifier.name}': {error}") from None
        #: whether any member ranks ties by atom switches: falsify() then computes them
        self.uses_atom_switches = any(f.uses_atom_switches for f in self._falsifiers)
        self.choices: list[int] = []
        self.spent = [0] * k
        self.levels = [math.inf] * k
        self._next = 0
        self._playing: int | None = None

    def ask(self, n: int) -> FloatArray:
        """``n`` points of the member whose round this is."""
        self._playing = self._next
        return self._falsifiers[self._playing].ask(n)

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Tell the playing member its points; rank it again and choose the next member."""
        self._tell(points, robustness, None)

    def tell_with_switches(
        self, points: FloatArray, robustness: FloatArray, switches: FloatArray
    ) -> None:
        """:meth:`tell`, the atom switch counts passed on to a member that ranks by them."""
        self._tell(points, robustness, switches)

    def _tell(
        self, points: FloatArray, robustness: FloatArray, switches: FloatArray | None
    ) -> None:
        if self._playing is None:
            raise ConfigError("portfolio: tell() without a preceding ask()")
        i, self._playing = self._playing, None
        p, rho = check_told(points, robustness, self.dim)
        if switches is None:
            self._falsifiers[i].tell(p, rho)
        else:
            self._falsifiers[i].tell_with_switches(p, rho, switches)
        self.levels[i] = min(self.levels[i], float(np.quantile(finite(rho), self.quantile)))
        self.choices.append(i)
        self.spent[i] += len(rho)
        self._next = self._choose()

    def _choose(self) -> int:
        """The member of the next round (module docstring: warmup and floor, then ``q_i``)."""
        k = len(self._falsifiers)
        least = max(self.warmup, self.floor * sum(self.spent))
        starved = [i for i in range(k) if self.spent[i] < least]
        if starved:
            return min(starved, key=lambda i: (self.spent[i], i))
        return min(range(k), key=lambda i: (self.levels[i], i))


def build_members(members: object) -> list[Falsifier]:
    """The member falsifiers ``members`` names (unseeded; :meth:`Falsifier.reset` seeds them).

    Raises:
        ConfigError: ``members`` is not a non-empty list of strings, names an unknown
            falsifier (with the closest name), a falsifier that needs gradients, a portfolio,
            bad options, or the same falsifier with the same options twice.
    """
    from mtlfalsify.falsify.registry import get_falsifier, make_falsifier, parse_method

    if isinstance(members, str) or not isinstance(members, Sequence):
        raise ConfigError(
            f"portfolio: members must be a list of falsifier names, got {members!r:.80} "
            """(e.g. --option 'members=["cma","cross-entropy:patience=5"]')"""
        )
    if not members:
        raise ConfigError("portfolio: members is empty; a portfolio needs at least one falsifier")
    built: list[Falsifier] = []
    seen: list[tuple[str, dict[str, Any]]] = []
    for index, entry in enumerate(members):
        where = f"portfolio: members[{index}]"
        if not isinstance(entry, str):
            raise ConfigError(f"{where} must be a string 'name' or 'name:key=value,...'")
        try:
            name, options = parse_method(entry)
            cls = get_falsifier(name)
        except (ConfigError, UnknownNameError) as error:
            raise ConfigError(f"{where}: {error}") from None
        if cls.needs_gradients:
            raise ConfigError(
                f"{where}: '{name}' needs the system's gradients, which a portfolio does not "
                "hand its members; run it on its own (--method gradient)"
            )
        if issubclass(cls, Portfolio):
            raise ConfigError(f"{where}: a portfolio cannot be a member of a portfolio")
        if (name, options) in seen:
            raise ConfigError(f"{where}: '{entry}' is in the portfolio twice; give each once")
        seen.append((name, options))
        try:
            built.append(make_falsifier(name, options))
        except ConfigError as error:
            raise ConfigError(f"{where}: {error}") from None
    return built


def _is_number(value: object) -> bool:
    """An int or float (numpy's too), not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
