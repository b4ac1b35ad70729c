"""Cross-entropy falsification (Sankaranarayanan and Fainekos, HSCC 2012; the paper's eq. (8)).

The cross-entropy method fits a sampling distribution ``p_theta`` to the unknown distribution of
low-robustness points by minimising the Kullback-Leibler divergence ``D(q, p_theta)`` (eq. (8))
over samples: draw ``N_s`` points from ``p_theta``, keep the ``m`` least robust (the elite), set
``theta`` to the maximum-likelihood fit of the elite, and smooth it toward the old ``theta``:
``theta <- alpha theta_old + (1 - alpha) theta_elite``. For a product family the fit is per
dimension:

* ``piecewise``: each coordinate piecewise uniform over ``cells`` equal cells; the fit is the
  elite's cell frequencies (S-TaLiRo: 25 cells, 50 samples a round, elite the lowest 20%,
  smoothing 0.5). A cell never empties completely, so no region is ever ruled out for good.
* ``gaussian``: each coordinate normal with the elite's mean and standard deviation (floored
  at ``min_std``), samples clipped to [0, 1] (or resampled when ``truncate``): clipping puts
  mass on the bounds, where bang-bang counterexamples live.
* ``mixed`` (the default; the paper combines both families): a mixture, each sample drawn
  from the piecewise family with probability ``mixture_weight`` and from the Gaussian
  otherwise; both are refitted to the same elite. The piecewise part keeps exploring the
  whole box while the Gaussian part concentrates fast around the elite.

Elitism (``keep_elite``, on by default; S-TaLiRo's method has it off): the elite (the least
robust; on ties this round's samples before the old elite) is chosen from this round's samples
*and the previous elite*, so the fitted distribution never forgets the best points found so
far. On the ARCH-COMP chasing-cars benchmark it is what makes CC4 falsifiable within budget
(measurements in ``docs/falsification.md``).

Defaults differ from S-TaLiRo's in two places, both measured on the chasing-cars benchmark
(``docs/falsification.md``): smoothing 0.3 instead of 0.5, and elitism on.

Restarts (``patience``): when the least robustness found has not improved for ``patience``
rounds in a row, the search has stalled (the Gaussian's deviations at their floor, the cells'
mass on a few cells, the elite unchanged): the distribution and the elite are reset to the
first round's, and the search continues from the generator's current state, a new stream of
samples. The best point found stays the run's result (:func:`~mtlfalsify.falsify.falsify`
keeps it), so a restart only spends the rest of the budget elsewhere. ``patience=0`` never
restarts (the method as published).

The first round is uniform in every family (the piecewise family starts uniform; the Gaussian
starts at mean 0.5 and the uniform's standard deviation, 1/sqrt(12)).

Flat rounds (``vertex_probability`` ``q``, 0.5 by default): a round whose samples all have
the robustness of the old elite ranks nothing by robustness. A spec whose robustness takes a
few values and the same one on most inputs (the ARCH-COMP gear specs AT51-AT54, built on
``0.5 - |gear - k|``) gives such rounds, and the search is then a sampler whose hit rate
decides everything. Two things then guide it:

* *The atoms' truth changes.* Points of equal robustness are ranked by how often the spec's
  atoms change truth value along their trace, more first
  (:meth:`mtlfalsify.spec.Spec.atom_switches`, which :func:`~mtlfalsify.falsify.falsify`
  computes for this falsifier): a trace whose gear enters and leaves gear 4 often has more
  chances to leave it too soon. On AT54 instance 1 every one of the 44 violating samples of
  30,000 uniform ones has at least 2 switches, as a quarter of the samples have (0.56 % of
  those violate, none of the rest; ``docs/falsification.md``). Robustness still ranks first;
  the count only breaks its ties.
* *The faces of the box.* The family gains point masses on the bounds: each coordinate of a
  sample is, with probability ``w_j``, moved to 0 or 1 (equally likely), which covers the
  faces, edges and vertices where saturated inputs live (AT51's violations need them:
  1 in 30,000 uniform samples). ``w_j`` starts at ``q`` and is fitted like the other
  parameters: ``w_j <- alpha w_j + (1 - alpha) f_j``, ``f_j`` the share of the elite whose
  coordinate ``j`` sits at a bound.

After a flat round whose points differ in their switch counts, the next round is drawn from
the fit, each coordinate then moved to a face with probability ``w_j``. After a flat round
whose switch counts tie too (or that has none: a stand-in spec without ``atom_switches``), the
elite is arbitrary (the tie rule above) and the next round ignores the fit: each coordinate
at a bound with probability ``q``, uniform otherwise,
``p(x_j) = (q / 2) (delta_0 + delta_1) + (1 - q) U[0, 1]``. ``q = 0`` turns both off (the
fit's samples). A round with any spread in its robustness is fitted and sampled as above.
"""

from __future__ import annotations

import math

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

FAMILIES = ("piecewise", "gaussian", "mixed")


#: The most cells per coordinate of the piecewise family (a (d, cells) table of floats).
MAX_CELLS = 10_000
#: The largest ``patience`` (rounds), far beyond any budget's round count.
MAX_PATIENCE = 1_000_000


def bounds_or_uniform(rng: np.random.Generator, n: int, dim: int, q: float) -> FloatArray:
    """``n`` points of [0, 1]^dim, each coordinate at a bound with probability ``q``.

    The per-coordinate density ``(q / 2) (delta_0 + delta_1) + (1 - q) U[0, 1]`` of the flat
    rounds (module docstring): independently per coordinate, 0 or 1 (equally likely) with
    probability ``q``, else uniform.
    """
    at_bound = rng.random((n, dim)) < q
    bounds = rng.integers(0, 2, (n, dim)).astype(np.float64)
    points: FloatArray = np.where(at_bound, bounds, rng.random((n, dim)))
    return points


def with_faces(rng: np.random.Generator, points: FloatArray, weights: FloatArray) -> FloatArray:
    """``points`` with coordinate ``j`` of each moved to 0 or 1 (alike) with probability ``w_j``.

    The point masses on the faces of the module docstring: a sample ``x`` of the fit becomes
    ``x'_j = b_j`` (``b_j`` 0 or 1, each with probability 1/2) with probability ``w_j``, else
    ``x_j``.
    """
    at_bound = rng.random(points.shape) < weights
    bounds = rng.integers(0, 2, points.shape).astype(np.float64)
    moved: FloatArray = np.where(at_bound, bounds, points)
    return moved


class CrossEntropy(Falsifier):
    """The cross-entropy method over [0, 1]^d (module docstring).

    Args:
        family: ``"piecewise"``, ``"gaussian"`` or ``"mixed"``.
        samples: Points per round ``N_s``.
        elite_fraction: Share of a round kept as the elite, ``m = ceil(fraction * N_s)``.
        smoothing: ``alpha``, the weight of the old parameters in each update.
        cells: Cells per coordinate of the piecewise family.
        mixture_weight: Probability of drawing from the piecewise family in ``mixed``.
        min_std: Floor of the Gaussian standard deviations.
        truncate: Resample (instead of clip) Gaussian coordinates outside [0, 1].
        keep_elite: Select the elite from this round and the previous elite together
            (elitist cross-entropy), instead of from this round alone.
        patience: Rounds without a new least robustness after which the search restarts
            from the first round's distribution (0: never).
        vertex_probability: After a flat round (its samples and the old elite all equally
            robust), the probability ``q`` that a coordinate of the next round's samples sits
            at a bound of the box: the first value of the fitted face weights ``w_j``, and
            the fixed one of the uniform draws after a round whose switch counts tie too
            (module docstring); 0: sample the fit.
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.

    Attributes:
        face_weights: ``w_j``, each coordinate's probability of a bound after a flat round
            whose points differ in their switch counts (after :meth:`reset`).
    """

    name = "cross-entropy"
    uses_atom_switches = True

    def __init__(
        self,
        *,
        family: str = "mixed",
        samples: int = 50,
        elite_fraction: float = 0.2,
        smoothing: float = 0.3,
        cells: int = 25,
        mixture_weight: float = 0.5,
        min_std: float = 0.02,
        truncate: bool = False,
        keep_elite: bool = True,
        patience: int = 10,
        vertex_probability: float = 0.5,
        seed: Seed = 0,
    ) -> None:
        super().__init__(seed=seed)
        self.family = family
        self.samples = samples
        self.elite_fraction = elite_fraction
        self.smoothing = smoothing
        self.cells = cells
        self.mixture_weight = mixture_weight
        self.min_std = min_std
        self.truncate = truncate
        self.keep_elite = keep_elite
        self.patience = patience
        self.vertex_probability = vertex_probability

    @property
    def batch_size(self) -> int:
        """Points per round: ``samples``."""
        return self.samples

    def _start(self) -> None:
        if self.family not in FAMILIES:
            raise ConfigError(
                f"cross-entropy: unknown family '{self.family}' (known: {', '.join(FAMILIES)})"
            )
        check_count("cross-entropy", "samples", self.samples, 1, MAX_POINTS_PER_ROUND)
        check_count("cross-entropy", "cells", self.cells, 1, MAX_CELLS)
        check_count("cross-entropy", "patience", self.patience, 0, MAX_PATIENCE)
        for name in ("elite_fraction", "mixture_weight"):
            if not 0 < getattr(self, name) <= 1:
                raise ConfigError(f"cross-entropy: {name} must lie in (0, 1]")
        if not 0 <= self.vertex_probability <= 1:
            raise ConfigError("cross-entropy: vertex_probability must lie in [0, 1]")
        if not 0 <= self.smoothing < 1:
            raise ConfigError("cross-entropy: smoothing must lie in [0, 1)")
        if not self.min_std > 0:
            raise ConfigError("cross-entropy: min_std must be positive")
        self._best = math.inf
        self._stalled = 0
        #: Rounds at which the search restarted (1-based, counting every told round).
        self.restart_rounds: list[int] = []
        self._told_rounds = 0
        self._restart()

    def _restart(self) -> None:
        """The first round's state: uniform families, no elite."""
        self.probabilities = np.full((self.dim, self.cells), 1.0 / self.cells)
        self.mean = np.full(self.dim, 0.5)
        self.std = np.full(self.dim, 1.0 / math.sqrt(12.0))
        self._first_round = True
        self._flat = False  # the last round told tied with the old elite in robustness
        self._ranked = False  # ... and its switch counts differ: the elite is not arbitrary
        self._elite = np.empty((0, self.dim))
        self._elite_rho = np.empty(0)
        self._elite_switches = np.empty(0)
        self.face_weights = np.full(self.dim, float(self.vertex_probability))

    def ask(self, n: int) -> FloatArray:
        """``n`` points from the current distribution (uniform in the first round).

        After a flat round: the fit with the face weights, or the vertex-or-uniform density
        where the switch counts tied too (module docstring).
        """
        if self._flat and self.vertex_probability > 0:
            if self._ranked:
                return with_faces(self.rng, self._sample_fit(n), self.face_weights)
            return bounds_or_uniform(self.rng, n, self.dim, self.vertex_probability)
        return self._sample_fit(n)

    def _sample_fit(self, n: int) -> FloatArray:
        """``n`` points of the fitted family (uniform cells in the first round)."""
        if self._first_round or self.family == "piecewise":
            return self._sample_piecewise(n)
        if self.family == "gaussian":
            return self._sample_gaussian(n)
        from_piecewise = self.rng.random(n) < self.mixture_weight
        points = self._sample_gaussian(n)
        points[from_piecewise] = self._sample_piecewise(int(from_piecewise.sum()))
        return points

    def _sample_piecewise(self, n: int) -> FloatArray:
        """Inverse-CDF choice of a cell per coordinate, then uniform inside the cell."""
        cdf = np.cumsum(self.probabilities, axis=1)
        u = self.rng.random((n, self.dim))
        cell = (u[:, :, None] * cdf[None, :, -1:] >= cdf[None, :, :]).sum(axis=2)
        cell = np.minimum(cell, self.cells - 1)
        points: FloatArray = (cell + self.rng.random((n, self.dim))) / self.cells
        return points

    def _sample_gaussian(self, n: int) -> FloatArray:
        points = self.mean + self.std * self.rng.standard_normal((n, self.dim))
        if self.truncate:
            for _ in range(50):  # rejection: P(outside) per coordinate is bounded away from 1
                outside = (points < 0) | (points > 1)
                if not outside.any():
                    break
                redraw = self.mean + self.std * self.rng.standard_normal((n, self.dim))
                points = np.where(outside, redraw, points)
        clipped: FloatArray = np.clip(points, 0.0, 1.0)
        return clipped

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """:meth:`tell_with_switches` with no switch counts: ties go to the newest points."""
        self.tell_with_switches(points, robustness, np.zeros(len(np.atleast_1d(robustness))))

    def tell_with_switches(
        self, points: FloatArray, robustness: FloatArray, switches: FloatArray
    ) -> None:
        """Fit both families and the face weights to the elite and smooth toward the old fit.

        The elite is the least robust, ties broken by more atom ``switches`` (module
        docstring), then by this round before the old elite. After the fit, a round that
        leaves the least robustness where it was counts toward ``patience``; at ``patience``
        such rounds in a row the search restarts.
        """
        p, rho = check_told(points, robustness, self.dim)
        counts_told = check_switches(switches, rho.size)
        self._told_rounds += 1
        round_best = float(rho.min())
        improved = round_best < self._best
        self._best = min(self._best, round_best)
        n_elite = max(1, math.ceil(self.elite_fraction * len(rho)))
        if self.keep_elite:  # the new round first: it wins ties against the old elite
            p = np.concatenate([p, self._elite])
            rho = np.concatenate([rho, self._elite_rho])
            counts_told = np.concatenate([counts_told, self._elite_switches])
        # on a flat stretch (a spec whose robustness is +-c until violated) with tied switch
        # counts the elite is then the newest samples, where the old elite first would keep
        # the first points drawn forever and collapse the distribution onto them
        flat = bool(rho.min() == rho.max())  # nothing to rank: the round and the old elite tie
        order = np.lexsort((-counts_told, rho))[:n_elite]  # stable: arrival order last
        elite = p[order]
        self._elite, self._elite_rho = elite, rho[order]
        self._elite_switches = counts_told[order]
        a = self.smoothing
        cell = np.minimum((elite * self.cells).astype(np.int64), self.cells - 1)
        counts = np.zeros((self.dim, self.cells))
        np.add.at(counts, (np.broadcast_to(np.arange(self.dim), cell.shape), cell), 1.0)
        self.probabilities = a * self.probabilities + (1 - a) * counts / n_elite
        self.mean = a * self.mean + (1 - a) * elite.mean(axis=0)
        elite_std = elite.std(axis=0) if n_elite > 1 else np.zeros(self.dim)
        self.std = np.maximum(a * self.std + (1 - a) * elite_std, self.min_std)
        on_face = ((elite == 0.0) | (elite == 1.0)).mean(axis=0)
        self.face_weights = a * self.face_weights + (1 - a) * on_face
        self._first_round = False
        self._flat = flat
        self._ranked = bool(counts_told.min() < counts_told.max())
        self._stalled = 0 if improved else self._stalled + 1
        if self.patience and self._stalled >= self.patience:
            self.restart_rounds.append(self._told_rounds)
            self._stalled = 0
            self._restart()
