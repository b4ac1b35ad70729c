"""Signed Euclidean distance to convex sets: the robustness of set predicates.

The robustness of ``(e1, ..., ek) in S`` at a sample is the signed distance of eq. (5) of the
paper (``Dist_d``): the distance from the point ``y = (e1, ..., ek)`` to the complement of ``S``
when ``y`` is in ``S``, and minus the distance from ``y`` to ``S`` when it is not:

    Dist(y, S) = inf {d(y, x) : x not in S}    if y in S
    Dist(y, S) = -inf {d(y, x) : x in S}       if y not in S

The paper's eq. (6) writes ``d(y, x) = ||y - x||^2``, a *squared* norm. We use the Euclidean
distance ``||y - x||`` instead: it has the unit of the signals, so a set predicate and the
equivalent linear predicate (``x in halfspace(a=[1], b=c)`` versus ``x <= c``) have the same
robustness and can be mixed in ``min``/``max`` without one dominating by its scale.

Closed forms: boxes (bounds may be infinite), half-spaces, balls, and the inside distance of a
polytope ``{x : A x <= b}``, which is ``min_i (b_i - a_i . x) / ||a_i||`` because the complement
is the union of the open half-spaces ``a_i . x > b_i``. The outside distance to a polytope is
the projection QP ``min ||y - x|| s.t. A x <= b``. It is solved exactly, vectorised over points:
active sets are guessed and accepted only when the KKT conditions prove the candidate optimal
(:func:`_project_by_active_sets`); points left over take the minimum over all faces of the
polytope (:func:`_project_by_faces`). Neither is an iterative method with a stopping tolerance;
both are checked against cvxpy in the tests.

>>> from mtlfalsify.syntax.ast import Box
>>> signed_distance(Box(lo=(0.0, 0.0), hi=(2.0, 1.0)), [[1.0, 0.25], [5.0, 5.0]]).round(6)
array([ 0.25, -5.  ])
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from mtlfalsify.errors import ConfigError
from mtlfalsify.syntax.ast import Ball, Box, ConvexSet, HalfSpace, Polytope

FloatArray = NDArray[np.float64]

#: Relative slack when testing a candidate projection for membership in the polytope: the
#: exact projection satisfies ``A x <= b`` up to rounding of a few ulps.
_FEASIBILITY_RTOL = 1e-9
#: Rounds of active-set guessing before the remaining points go to face enumeration.
_ACTIVE_SET_ROUNDS = 16
#: Upper bound on temporaries of the batched polytope projection (elements per chunk).
_CHUNK_ELEMENTS = 1 << 21


def signed_distance(region: ConvexSet, points: ArrayLike) -> FloatArray:
    """Return the signed Euclidean distance of each point to a convex set (eqs. (5)-(6)).

    ``Dist(y, S) = dist(y, complement of S)`` for ``y`` in ``S`` and ``-dist(y, S)`` otherwise,
    with the Euclidean distance ``||y - x||`` (the paper's eq. (6) writes the squared norm; see
    the module docstring for why we do not square). The result is positive in the interior,
    ``0`` on the boundary and negative outside; it is ``+inf`` inside a box with no finite bound
    (the whole space, whose complement is empty).

    Args:
        region: A :class:`Box`, :class:`HalfSpace`, :class:`Polytope` or :class:`Ball` of
            dimension ``k``.
        points: Array of shape ``(..., k)``; the last axis holds the coordinates.

    Returns:
        Float64 array of shape ``(...)``. Points with a non-finite coordinate give NaN.

    Raises:
        ConfigError: If the region is malformed or empty, or the last axis of ``points`` is not
            of length ``k``.
    """
    prepared = _prepare(region)
    y = np.asarray(points, dtype=np.float64)
    if y.ndim == 0 or y.shape[-1] != prepared.dimension:
        raise ConfigError(
            f"points have shape {y.shape}; the set is {prepared.dimension}-dimensional, so the "
            f"last axis must have length {prepared.dimension}"
        )
    flat = y.reshape(-1, prepared.dimension)
    finite = np.isfinite(flat).all(axis=1)
    out = np.full(flat.shape[0], np.nan)
    if finite.all():
        out = prepared.distance(flat)
    elif finite.any():
        out[finite] = prepared.distance(flat[finite])
    return out.reshape(y.shape[:-1])


def validate_region(region: ConvexSet) -> int:
    """Check that a convex set is well-formed and non-empty, and return its dimension ``k``.

    Resolvers call this to report a bad ``set`` declaration where it is written. The checks
    (finite entries, matching lengths, ``lo <= hi``, ``radius >= 0``, no zero normal, a
    feasible ``A x <= b``) are the ones :func:`signed_distance` relies on.

    Raises:
        ConfigError: Describing the first problem found.
    """
    return _prepare(region).dimension


# --------------------------------------------------------------------------- closed forms


#: Below this a square is subnormal: ``sqrt(sum(d^2))`` has lost bits.
_SQRT_TINY = float(np.sqrt(np.finfo(np.float64).tiny))


def row_norms(d: FloatArray) -> FloatArray:
    """Euclidean norm of each row of ``d`` (N, k), exact where ``sum(d^2)`` under/overflows.

    The plain ``sqrt(sum(d * d))`` (the same floats as ``np.linalg.norm``) is kept wherever it
    is exact; rows whose squares overflow to inf or underflow (to subnormals or 0) although
    ``d`` is finite and nonzero are recomputed scaled by their largest entry,
    ``m sqrt(sum((d/m)^2))`` (``||(1e200, 0)||`` is 1e200, not inf; ``||(1e-200, 0)||`` is
    1e-200, not 0).
    """
    with np.errstate(over="ignore", under="ignore"):
        plain = np.sqrt((d * d).sum(axis=1))
    finite = np.isfinite(d).all(axis=1)
    # below sqrt(tiny) the squares are subnormal (fewer bits) or 0: inexact, so redone too
    partly_underflowed = (plain < _SQRT_TINY) & (d != 0.0).any(axis=1)
    redo = finite & (np.isinf(plain) | partly_underflowed)
    if redo.any():
        rows = d[redo]
        scale = np.abs(rows).max(axis=1)
        plain[redo] = scale * np.sqrt(((rows / scale[:, None]) ** 2).sum(axis=1))
    return plain


@dataclass(frozen=True)
class _PreparedBox:
    """``{x : lo <= x <= hi}``; ``finite_lo``/``finite_hi`` mark the faces that exist."""

    lo: FloatArray
    hi: FloatArray

    @property
    def dimension(self) -> int:
        return self.lo.size

    def distance(self, y: FloatArray) -> FloatArray:
        # Outside: the nearest point clips each coordinate, so the distance is the norm of the
        # per-axis excess. Inside: the nearest boundary point moves one coordinate to its
        # nearest finite face (an infinite bound is never reached: the margin is +inf).
        above_lo = y - self.lo
        below_hi = self.hi - y
        excess = np.maximum(np.maximum(-above_lo, -below_hi), 0.0)
        outside = row_norms(excess)
        margin = np.minimum(above_lo, below_hi).min(axis=1)
        return np.where(outside > 0.0, -outside, margin)


@dataclass(frozen=True)
class _PreparedHalfSpace:
    """``{x : n . x <= c}`` with the normal scaled to unit length."""

    normal: FloatArray
    offset: float

    @property
    def dimension(self) -> int:
        return self.normal.size

    def distance(self, y: FloatArray) -> FloatArray:
        # With ||n|| = 1, c - n . y is the signed distance to the boundary hyperplane, which is
        # both the distance to the complement (inside) and minus the distance to the set.
        return self.offset - _dot_rows(y, self.normal[None, :])[:, 0]


@dataclass(frozen=True)
class _PreparedBall:
    """``{x : ||x - center|| <= radius}``."""

    center: FloatArray
    radius: float

    @property
    def dimension(self) -> int:
        return self.center.size

    def distance(self, y: FloatArray) -> FloatArray:
        # The nearest boundary point lies on the ray from the center through y, on both sides.
        with np.errstate(over="ignore"):  # a difference past the float range is inf, honestly
            return self.radius - row_norms(y - self.center)


# --------------------------------------------------------------------------- polytopes


@dataclass(frozen=True)
class _PreparedPolytope:
    """``{x : N x <= c}`` with unit rows ``N`` (``m`` rows in ``k`` dimensions)."""

    normals: FloatArray  # (m, k), unit rows
    offsets: FloatArray  # (m,)

    @property
    def dimension(self) -> int:
        return self.normals.shape[1]

    def distance(self, y: FloatArray) -> FloatArray:
        margins = (self.offsets - _dot_rows(y, self.normals)).min(axis=1)
        out = margins.copy()
        outside = np.flatnonzero(margins < 0.0)
        if outside.size:
            out[outside] = -self._outside_distance(y[outside])
        return out

    @functools.cached_property
    def faces(self) -> tuple[FloatArray, FloatArray]:
        """The affine hulls of the proper faces, from :func:`_polytope_faces` (computed once)."""
        return _polytope_faces(self.normals, self.offsets)

    def _outside_distance(self, y: FloatArray) -> FloatArray:
        """Distance from points outside the polytope to it, exactly.

        Most points are settled by :func:`_project_by_active_sets`; the rest (it gives up after
        a few rounds or on linearly dependent active rows) by :func:`_project_by_faces`.
        """
        out = np.full(y.shape[0], np.nan)
        settled = _project_by_active_sets(self.normals, self.offsets, y, out)
        if not settled.all():
            rest = np.flatnonzero(~settled)
            out[rest] = _project_by_faces(self.normals, self.offsets, *self.faces, y[rest])
        return out


def _dot_rows(points: FloatArray, matrix: FloatArray) -> FloatArray:
    """``points @ matrix.T`` summed in a fixed order per entry, without BLAS.

    BLAS picks kernels by array size, so ``y @ a`` for one point can differ in the last ulp
    from the same point's row in a larger batch; here each entry depends only on its own row,
    so batched and unbatched traces give identical robustness.
    """
    out = points[:, :1] * matrix[:, 0]
    for j in range(1, points.shape[1]):  # k is the set's dimension: a handful of passes
        out += points[:, j : j + 1] * matrix[:, j]
    return out


def _tolerance(offsets: FloatArray, y: FloatArray) -> FloatArray:
    """Per-point slack allowed in the optimality checks: a few ulps of the problem's scale."""
    return _FEASIBILITY_RTOL * (1.0 + np.abs(offsets).max() + np.abs(y).max(axis=1))


def _gram_inverse(rows: FloatArray) -> FloatArray | None:
    """``(N N^T)^-1`` of independent unit rows ``N``; None where they are (nearly) dependent.

    The rank test's tolerance passes rows 2e-10 apart ((0, 1) and (1e-10, 0.5) scaled):
    their Gram matrix is singular in floats, so the inversion's error also means dependent
    (the caller then restarts the guess or enumerates faces).
    """
    if np.linalg.matrix_rank(rows, tol=1e-10) < rows.shape[0]:
        return None
    try:
        return np.linalg.inv(rows @ rows.T)
    except np.linalg.LinAlgError:
        return None


def _project_by_active_sets(
    normals: FloatArray, offsets: FloatArray, y: FloatArray, out: FloatArray
) -> NDArray[np.bool_]:
    """Project points onto ``{x : N x <= c}`` by guessing active sets and proving optimality.

    For a guess ``S`` the candidate is the projection ``p = y - N_S^T lam`` onto
    ``{N_S x = c_S}``, with ``lam = (N_S N_S^T)^-1 (N_S y - c_S)``. If ``lam >= 0`` and
    ``N p <= c``, the KKT conditions of ``min ||x - y||^2 s.t. N x <= c`` hold, so ``p`` is the
    unique projection and ``||y - p||`` the exact distance. Otherwise, as in a primal-dual
    active-set method, the guess gains the row ``p`` violates most and loses the row with the
    most negative multiplier. The first guess is the set of rows ``y`` violates (right at once
    for boxes), or the row it violates most when those are dependent. Points are
    grouped by guess so that each round is vectorised. Writes the distances of the points it
    settles into ``out`` and returns which points those are; the others (a guess with linearly
    dependent rows, an empty guess, or no proof within the rounds) are left unsettled.
    """
    m = normals.shape[0]
    settled = np.zeros(y.shape[0], dtype=bool)
    if m > 62:  # the guesses are encoded as bits of an int64
        return settled
    tolerance = _tolerance(offsets, y)
    bits = np.left_shift(np.int64(1), np.arange(m, dtype=np.int64))
    slack = _dot_rows(y, normals) - offsets
    violated = slack > tolerance[:, None]
    most_violated = bits[np.argmax(slack, axis=1)]
    # a point can be outside by less than the tolerance on every row (offsets of 1e32 from a
    # row scaled 1e-33 make it huge): no row is "violated", so start from the most violated
    count = violated.sum(axis=1)
    guess = np.where((count > 0) & (count <= normals.shape[1]), violated @ bits, most_violated)
    pending = np.arange(y.shape[0])
    inverses: dict[int, FloatArray | None] = {}  # guess -> (N_S N_S^T)^-1, None if dependent
    for round_number in range(_ACTIVE_SET_ROUNDS):
        codes, inverse = np.unique(guess[pending], return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        groups = np.split(pending[order], np.cumsum(np.bincount(inverse))[:-1])
        for code, members in zip(codes.tolist(), groups, strict=True):
            rows = np.flatnonzero(code & bits)
            rows_matrix = normals[rows]
            if code not in inverses:
                inverses[code] = _gram_inverse(rows_matrix)
            gram_inverse = inverses[code]
            if gram_inverse is None:  # restart from one row, or leave to face enumeration
                guess[members] = most_violated[members] if round_number == 0 else -1
                continue
            points = y[members]
            residuals = _dot_rows(points, rows_matrix) - offsets[rows]
            multipliers = _dot_rows(residuals, gram_inverse.T)
            projections = points - _dot_rows(multipliers, rows_matrix.T)
            slack = _dot_rows(projections, normals) - offsets
            violated = slack.max(axis=1) > tolerance[members]
            negative = multipliers.min(axis=1) < -tolerance[members]
            optimal = ~violated & ~negative
            done = members[optimal]
            out[done] = np.linalg.norm(points[optimal] - projections[optimal], axis=1)
            settled[done] = True
            added = np.where(violated, bits[np.argmax(slack, axis=1)], 0)
            removed = np.where(negative, bits[rows[np.argmin(multipliers, axis=1)]], 0)
            guess[members] = (code | added) & ~removed
        pending = pending[~settled[pending] & (guess[pending] > 0)]
        if pending.size == 0:
            break
    return settled


def _project_by_faces(
    normals: FloatArray,
    offsets: FloatArray,
    face_maps: FloatArray,
    face_shifts: FloatArray,
    y: FloatArray,
) -> FloatArray:
    """Distance from points outside ``{x : N x <= c}`` to it, as a minimum over its faces.

    The projection ``p`` of ``y`` lies in the relative interior of exactly one face ``F``, and
    ``y - p`` is in the normal cone there, spanned by the rows tight on ``F``, hence orthogonal
    to ``aff(F)``: ``p`` is the projection of ``y`` onto ``aff(F)``. Every other candidate that
    lies in the polytope is a feasible point, so it is no closer. The minimum of
    ``||y - proj_aff(F)(y)||`` over the candidates inside the polytope is therefore exact.
    ``face_maps[f] @ y + face_shifts[f]`` is the projection onto the affine hull of face ``f``.
    """
    n_faces, k = face_shifts.shape
    flat_maps = face_maps.reshape(n_faces * k, k)
    tolerance = _tolerance(offsets, y)
    out = np.empty(y.shape[0])
    chunk = max(1, _CHUNK_ELEMENTS // (n_faces * k * max(k, offsets.size)))
    for start in range(0, y.shape[0], chunk):
        block = y[start : start + chunk]
        candidates = _dot_rows(block, flat_maps).reshape(-1, n_faces, k) + face_shifts
        slack = _dot_rows(candidates.reshape(-1, k), normals).reshape(-1, n_faces, offsets.size)
        slack -= offsets  # <= 0 inside
        feasible = slack.max(axis=2) <= tolerance[start : start + chunk, None]
        gaps = candidates - block[:, None, :]
        squared = np.where(feasible, (gaps * gaps).sum(axis=2), np.inf)
        out[start : start + chunk] = np.sqrt(squared.min(axis=1))
    return out


def _polytope_faces(normals: FloatArray, offsets: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Enumerate the affine hulls of the proper faces of ``{x : N x <= c}``.

    A face is the polytope intersected with ``{N_S x = c_S}`` for a set ``S`` of rows; its
    affine hull is given by a linearly independent such ``S`` of size ``1..k``. Sets are grown
    level by level (a superset of an empty or dependent set is empty or dependent, so only
    feasible independent sets are extended) and each is kept when a linear program finds a
    point of the polytope on it. Sets with the same affine subspace are merged.

    Returns:
        ``(maps, shifts)``: for each face, ``I - N_S^T (N_S N_S^T)^-1 N_S`` and
        ``N_S^T (N_S N_S^T)^-1 c_S``, so that ``maps @ y + shifts`` projects ``y`` onto it.
    """
    m, k = normals.shape
    maps: list[FloatArray] = []
    shifts: list[FloatArray] = []
    seen: set[bytes] = set()
    level: list[tuple[int, ...]] = [()]
    for _ in range(min(m, k)):
        grown: list[tuple[int, ...]] = []
        for rows in level:
            for j in range((rows[-1] + 1) if rows else 0, m):
                subset = (*rows, j)
                rows_matrix = normals[list(subset)]
                if np.linalg.matrix_rank(rows_matrix, tol=1e-10) < len(subset):
                    continue
                if not _touches_polytope(rows_matrix, offsets[list(subset)], normals, offsets):
                    continue
                grown.append(subset)
                solve = np.linalg.solve(rows_matrix @ rows_matrix.T, np.eye(len(subset)))
                pseudo_inverse = rows_matrix.T @ solve
                face_map = np.eye(k) - pseudo_inverse @ rows_matrix
                shift = pseudo_inverse @ offsets[list(subset)]
                key = (np.round(np.concatenate([face_map.ravel(), shift]), 9) + 0.0).tobytes()
                if key not in seen:
                    seen.add(key)
                    maps.append(face_map)
                    shifts.append(shift)
        level = grown
    return np.array(maps).reshape(-1, k, k), np.array(shifts).reshape(-1, k)


def _touches_polytope(
    rows_matrix: FloatArray, rows_offsets: FloatArray, normals: FloatArray, offsets: FloatArray
) -> bool:
    """Return whether ``{x : N_S x = c_S, N x <= c}`` is non-empty (a feasibility LP)."""
    k = normals.shape[1]
    result = linprog(
        np.zeros(k),
        A_ub=normals,
        b_ub=offsets,
        A_eq=rows_matrix,
        b_eq=rows_offsets,
        bounds=[(None, None)] * k,
        method="highs",
    )
    return bool(result.status == 0)


# --------------------------------------------------------------------------- validation


_Prepared = _PreparedBox | _PreparedHalfSpace | _PreparedBall | _PreparedPolytope


@functools.lru_cache(maxsize=256)
def _prepare(region: ConvexSet) -> _Prepared:
    """Validate a region once and precompute what its distance needs (cached per region)."""
    if isinstance(region, Box):
        lo, hi = _vector(region.lo, "box lo"), _vector(region.hi, "box hi")
        if lo.size != hi.size:
            raise ConfigError(f"box lo has {lo.size} entries but hi has {hi.size}")
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise ConfigError("box bounds must not be NaN")
        if (lo == math.inf).any() or (hi == -math.inf).any() or (lo > hi).any():
            axis = int(np.flatnonzero((lo == math.inf) | (hi == -math.inf) | (lo > hi))[0])
            raise ConfigError(f"box is empty: on axis {axis}, lo={lo[axis]} > hi={hi[axis]}")
        return _PreparedBox(lo, hi)
    if isinstance(region, HalfSpace):
        a = _finite(_vector(region.a, "halfspace a"), "halfspace a")
        b = float(_finite(np.asarray([region.b], dtype=np.float64), "halfspace b")[0])
        norm = float(row_norms(a[None, :])[0])  # (np.linalg.norm of (1e-203, 0) is 0)
        if norm == 0.0:
            raise ConfigError("halfspace normal a must not be the zero vector")
        return _PreparedHalfSpace(a / norm, b / norm)
    if isinstance(region, Ball):
        center = _finite(_vector(region.center, "ball center"), "ball center")
        radius = float(region.radius)
        if not math.isfinite(radius) or radius < 0.0:
            raise ConfigError(f"ball radius must be finite and >= 0, got {radius}")
        return _PreparedBall(center, radius)
    if isinstance(region, Polytope):
        return _prepare_polytope(region)
    raise ConfigError(f"not a convex set: {region!r}")


def _prepare_polytope(region: Polytope) -> _PreparedPolytope:
    """Validate ``A x <= b`` (rectangular, finite, no zero row, non-empty) and find its faces."""
    if len(region.A) == 0:
        raise ConfigError("polytope needs at least one row in A")
    if len({len(row) for row in region.A}) != 1 or len(region.A[0]) == 0:
        raise ConfigError("polytope A must be a non-empty rectangular matrix")
    a = _finite(np.asarray(region.A, dtype=np.float64), "polytope A")
    b = _finite(_vector(region.b, "polytope b"), "polytope b")
    if b.size != a.shape[0]:
        raise ConfigError(f"polytope A has {a.shape[0]} rows but b has {b.size} entries")
    norms = row_norms(a)  # (np.linalg.norm of a row (1e-203, 0) is 0)
    if (norms == 0.0).any():
        raise ConfigError(f"polytope A has a zero row (row {int(np.argmin(norms))})")
    with np.errstate(over="ignore"):  # a tiny row's offset overflows: refused below
        normals, offsets = a / norms[:, None], b / norms
    if not np.isfinite(offsets).all():
        row = int(np.argmin(np.isfinite(offsets)))
        raise ConfigError(
            f"polytope row {row}: b / |A row| is not finite (|A row| = {norms[row]:.3g}, "
            f"b = {b[row]:.3g}): the face lies beyond the largest float; scale the row up"
        )
    k = normals.shape[1]
    feasible = linprog(
        np.zeros(k), A_ub=normals, b_ub=offsets, bounds=[(None, None)] * k, method="highs"
    )
    if feasible.status != 0:
        raise ConfigError("polytope is empty: no x satisfies A x <= b")
    return _PreparedPolytope(normals, offsets)


def _vector(values: tuple[float, ...], what: str) -> FloatArray:
    """Return ``values`` as a non-empty 1-D float array."""
    vector = np.asarray(values, dtype=np.float64)
    if vector.ndim != 1 or vector.size == 0:
        raise ConfigError(f"{what} must be a non-empty list of numbers, got {values!r}")
    return vector


def _finite(array: FloatArray, what: str) -> FloatArray:
    """Return ``array`` after checking every entry is finite."""
    if not np.isfinite(array).all():
        raise ConfigError(f"{what} must be finite, got {array.tolist()!r}")
    return array
