"""CMA-ES (Hansen's ``cma`` package) as an ask/tell falsifier over [0, 1]^d.

The covariance matrix adaptation evolution strategy samples a population from a Gaussian,
ranks it by robustness and adapts the mean, step size and covariance to the ranking (Hansen,
"The CMA Evolution Strategy: A Tutorial", 2016). ``cma.CMAEvolutionStrategy`` is used as is,
with our generator as its source of normal deviates, so the same seed gives the same search
whatever else uses numpy's global random state.

**The box** (``boundary``). Requirements are often violated on a face of the input box: an
input held at a bound over part of the horizon (CC4 instance 1: no throttle from 17 to 33 s,
``throttle`` knots 2 and 3 both 0, the only counterexamples found). A smooth map of R^d onto
the box, cma's own ``BoundTransform`` (``boundary="transform"``), gives a face probability
zero. ``boundary="clip"`` (the default) samples the Gaussian unbounded and evaluates each sample
``x`` at its projection ``p(x) = clip(x, 0, 1)``, so every face and corner within reach of the
Gaussian has positive probability; cma ranks ``x`` by

    f(x) = rho(p(x)) + 0.1 * (max_j rho_j - min_j rho_j) * |x - p(x)|^2,

the max and min over the generation's finite robustness values (repair plus a quadratic
distance penalty, as cma's ``BoundPenalty`` after Hansen et al., "A method for handling
uncertainty in evolutionary optimization", IEEE TEC 2009, whose adaptive weights pull the mean
into the box harder). The penalty orders samples whose robustness (nearly) ties, e.g. those
that clip to the same point, by their distance to the box, so the mean does not drift off
along directions that leave the robustness unchanged (with a weight of 1e-3, 40% of the
coordinates of AT6c's instance-1 samples sat on a face and the runs slowed); scaled by the
generation's range, it keeps CMA-ES's invariance to affine changes of the robustness scale.
The faces cost a little where the counterexamples are inside the box (AT6a instance 1: 80 ->
103 mean simulations over seeds 10..29) and gain much where they lie on a face or a corner
(CC4 instance 1: 8/10 771 -> 10/10 296; CCx 140 -> 80), so clip is the default;
docs/falsification.md has the whole table.

**Restarts** (``restarts``). When CMA-ES stops by its own termination criteria (step size
collapsed, ranking flat) or, with ``patience=n > 0`` (default 20; 0: off), its run has not
lowered its least robustness for ``n`` generations, it restarts from a uniform random mean with
the population doubled (IPOP-CMA-ES, Auger and Hansen 2005), so the whole budget is spent
searching. cma's own criteria are sized for unlimited budgets (its stagnation test waits
``100 + 100 d^1.5 / lambda`` generations, 624 for d = 14 and lambda = 10, while a budget of
1,500 simulations is 150 generations of 10): a run stuck on a plateau (CC4's robustness 1.7 of
nearly constant inputs) otherwise never restarts.

**Ties** (a flat robustness: AT51-AT54's gear predicates are +-0.5 on nearly every input)
are ranked by the atoms' truth changes along each trace, more first
(:meth:`mtlfalsify.spec.Spec.atom_switches`, as cross-entropy's elite): samples whose ranked
values are equal get ``f - (eps / 2) (s - min s) / (max s - min s)``, ``eps`` below the least
gap between distinct values, so the order of distinct values never changes (a value no other
equals is told as it is) and CMA-ES, which uses only the ranking to adapt, sees a slope where
the robustness has none. On AT51 instance 1 cma alone falsifies 25 of 40 runs with it and
18 without, on AT54 instance 1 34 and 37 (seeds 0..39, docs/falsification.md).

Install with ``pip install mtlfalsify[optimizers]`` (or ``pip install cma``).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import (
    MAX_POINTS_PER_ROUND,
    Falsifier,
    FloatArray,
    Seed,
    check_count,
    check_switches,
    check_told,
)
from mtlfalsify.falsify.external import finite, require

BOUNDARIES = ("clip", "transform")
#: The distance penalty's weight, as a fraction of the generation's robustness range.
PENALTY = 0.1


def clip_penalty(raw: FloatArray, robustness: FloatArray) -> FloatArray:
    """``0.1 * (max rho - min rho) * |x - clip(x, 0, 1)|^2`` per sample (module docstring).

    ``raw`` are the unclipped samples ``(n, d)``; the range is over the finite values of
    ``robustness`` (0 when fewer than two differ).
    """
    finite_rho = robustness[np.isfinite(robustness)]
    spread = float(finite_rho.max() - finite_rho.min()) if finite_rho.size else 0.0
    outside: FloatArray = raw - np.clip(raw, 0.0, 1.0)
    penalty: FloatArray = PENALTY * spread * (outside**2).sum(axis=1)
    return penalty


def break_ties(values: FloatArray, switches: FloatArray) -> FloatArray:
    """``values`` with equal ones ordered by more ``switches`` (module docstring, "Ties").

    Each value some other one equals becomes ``v - (eps / 2) (s - min s) / (max s - min s)``,
    ``eps`` the least gap between distinct values and at most ``1e-9 max(1, max |v|)``; a
    value no other equals is kept exactly. The order of distinct values is kept, and equal
    values fall in the order of their counts.
    """
    distinct, inverse, count = np.unique(values, return_inverse=True, return_counts=True)
    tied = count[inverse] > 1
    span = float(switches.max() - switches.min()) if switches.size else 0.0
    if span == 0.0 or not tied.any():
        return values  # nothing to break: cma is told exactly the values
    scale = 1e-9 * max(1.0, float(np.abs(values).max()))
    eps = min(float(np.diff(distinct).min()), scale) if distinct.size > 1 else scale
    broken: FloatArray = values.copy()
    broken[tied] -= 0.5 * eps * (switches[tied] - switches.min()) / span
    return broken


class CMAES(Falsifier):
    """CMA-ES with IPOP restarts over the unit box (module docstring).

    Args:
        population: Points per generation (None: CMA-ES's default ``4 + 3 ln d``, at least
            10, so that small problems still get batched simulations).
        sigma0: Initial step size, as a fraction of the box side.
        restarts: Whether to restart (with a doubled population) when CMA-ES stops or stalls.
        patience: Generations without a new least robustness of the current run after which
            it restarts (0: only when CMA-ES stops by its own criteria).
        boundary: ``"clip"`` (evaluate the projection onto the box, so its faces have
            positive probability) or ``"transform"`` (cma's smooth map onto the box).
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.
    """

    name = "cma"
    uses_atom_switches = True

    def __init__(
        self,
        *,
        population: int | None = None,
        sigma0: float = 0.3,
        restarts: bool = True,
        patience: int = 20,
        boundary: str = "clip",
        seed: Seed = 0,
    ) -> None:
        super().__init__(seed=seed)
        self.population = population
        self.sigma0 = sigma0
        self.restarts = restarts
        self.patience = patience
        self.boundary = boundary

    @property
    def batch_size(self) -> int:
        """One generation."""
        return self._popsize

    def _start(self) -> None:
        self._cma = require("cma")
        if self.population is not None:
            check_count("cma", "population", self.population, 2, MAX_POINTS_PER_ROUND)
        check_count("cma", "patience", self.patience, 0, 10**9)
        if not 0 < self.sigma0 <= 1:
            raise ConfigError(f"cma: sigma0 must lie in (0, 1], got {self.sigma0!r}")
        if self.boundary not in BOUNDARIES:
            raise ConfigError(
                f"cma: boundary must be one of {', '.join(BOUNDARIES)}, got {self.boundary!r}"
            )
        default = max(10, 4 + int(3 * np.log(self.dim)))
        self._popsize = self.population or default
        self._new_strategy(np.full(self.dim, 0.5))

    def _new_strategy(self, mean: FloatArray) -> None:
        options: dict[str, Any] = {
            "bounds": [0.0, 1.0] if self.boundary == "transform" else [None, None],
            "popsize": self._popsize,
            "randn": lambda *shape: self.rng.standard_normal(shape),
            "seed": np.nan,  # no reseeding of numpy's global state: randn above is the source
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        self._es = self._cma.CMAEvolutionStrategy(mean, self.sigma0, options)
        self._asked: list[FloatArray] = []
        self._told: list[tuple[FloatArray, float, float]] = []
        self._run_best = np.inf
        self._stalled = 0

    def _should_restart(self) -> bool:
        stalled = self.patience > 0 and self._stalled >= self.patience
        return self.restarts and (stalled or self._es.stop())

    def ask(self, n: int) -> FloatArray:
        """The next ``n`` points of the current generation (a whole one when n = batch)."""
        if not self._asked:
            with warnings.catch_warnings():  # cma's note on far excursions of its box map
                warnings.filterwarnings("ignore", "elements of z2", UserWarning)
                asked = self._es.ask()
            self._asked = [np.asarray(x, dtype=np.float64) for x in asked]
        points = np.clip(np.array(self._asked[:n]), 0.0, 1.0)
        self._pending = self._asked[:n]
        self._asked = self._asked[n:]
        return points

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Rank the generation once all of it is told (CMA-ES needs whole generations).

        A completed generation may end the run (restart: module docstring).
        """
        self.tell_with_switches(points, robustness, np.zeros(len(np.atleast_1d(robustness))))

    def tell_with_switches(
        self, points: FloatArray, robustness: FloatArray, switches: FloatArray
    ) -> None:
        """:meth:`tell`, ties of the ranked values broken by more atom ``switches``."""
        _, rho = check_told(points, robustness, self.dim)
        counts = check_switches(switches, rho.size)
        self._told += list(zip(self._pending, rho.tolist(), counts.tolist(), strict=True))
        if not self._asked:
            xs, fs, ss = zip(*self._told, strict=True)
            raw, values = np.array(xs), np.array(fs)
            ranked = finite(values)
            if self.boundary == "clip":
                ranked = ranked + clip_penalty(raw, values)
            ranked = break_ties(ranked, np.array(ss))
            self._es.tell(list(xs), ranked.tolist())
            self._told = []
            least = float(values.min())
            self._stalled = 0 if least < self._run_best else self._stalled + 1
            self._run_best = min(self._run_best, least)
            if self._should_restart():  # here, so that batch_size is the next generation's
                self._popsize *= 2
                self._new_strategy(self.rng.random(self.dim))
