"""The corner phase of a falsification run: the box's structured extremes, proposed first.

Many requirements are violated at the extremes of the input box (full throttle without brake
violates the ARCH-COMP AT1 speed bound): Breach samples the corners of its parameter box before
its optimiser starts for this reason. :func:`corner_points` lists such proposals in the
*signal* terms of a :class:`~mtlfalsify.falsify.space.SearchSpace`. Call each initial state and
each input signal a *group*; a group is *active* unless its bounds are degenerate
(``lo == hi``), and ``m`` is the number of active groups. In order:

1. **Signal corners** -- every active group at ``lo`` or ``hi``: an initial state at a bound,
   an input held at a bound over the whole horizon (all its control values 0 or 1 in the unit
   box; its switch coordinates, which do not change a constant signal, at 0.5). All ``2^m``
   when ``2^m <= MAX_SIGNAL_CORNERS``, in binary order (group 1 is the most significant bit,
   so all-low comes first and all-high last); for larger ``m``: all-low, all-high, the ``2 m``
   corners that differ from one of those in one group, then distinct corners drawn uniformly,
   up to the cap.
2. **Faces** -- one active group at ``lo`` or ``hi``, the others at the middle of their
   bounds: ``2 m`` points (the first ``MAX_FACES`` of them), for ``m >= 2`` only (with one
   group they are the signal corners again).
3. **Random vertices** -- every unit-box coordinate 0 or 1 with probability 1/2 (switch
   coordinates included: bang-bang inputs with extreme switch times), as many as asked.

Inactive groups sit at 0.5 in the listed points (any value decodes to ``lo``). The phase is
the first ``count`` points of this sequence (:func:`default_corner_count` by default: the
signal corners, the faces, and as many random vertices as signal corners).
:func:`~mtlfalsify.falsify.run.falsify` simulates them before the falsifier's first proposal,
inside the budget, and does not tell them to the falsifier. Random draws come from a generator
seeded by the run's seed, separate from the falsifier's, so a run is the same for the same
seed and the falsifier's own proposals do not depend on the corner phase.

>>> from mtlfalsify.falsify.space import InputSignal, SearchSpace
>>> space = SearchSpace(inputs={"u": InputSignal((0, 1), 2, "linear"),
...                             "v": InputSignal((5, 5), 2, "linear")}, horizon=1, dt=1)
>>> points = corner_points(space, 3, seed=0)  # v is degenerate: m = 1, no faces
>>> points[:2].tolist()
[[0.0, 0.0, 0.5, 0.5], [1.0, 1.0, 0.5, 0.5]]
>>> bool(np.isin(points[2], [0.0, 1.0]).all())  # a random vertex
True
"""

from __future__ import annotations

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import MAX_POINTS_PER_ROUND, FloatArray, Seed
from mtlfalsify.falsify.space import SearchSpace

#: The most signal corners listed (``2^m`` for ``m <= 6``).
MAX_SIGNAL_CORNERS = 64
#: The most face points listed (``2 m`` for ``m <= 32``).
MAX_FACES = 64
#: The longest corner phase: one round of simulations.
MAX_CORNERS = MAX_POINTS_PER_ROUND
#: Mixed into the run's seed for the corner phase's generator (the falsifier has its own).
_STREAM = 0xC0A7E5


def _groups(space: SearchSpace) -> list[np.ndarray]:
    """The unit-box columns of each active group (initial state or input values)."""
    groups, col = [], 0
    for lo, hi in space.initial.values():
        if lo != hi:
            groups.append(np.array([col]))
        col += 1
    for sig in space.inputs.values():
        k = sig.control_points
        if sig.bounds[0] != sig.bounds[1]:
            groups.append(np.arange(col, col + k))
        col += sig.n_params
    return groups


def _one_off(m: int, base: int, count: int) -> np.ndarray:
    """The first ``count`` of the ``m`` patterns that differ from all-``base`` in one group."""
    rows = np.full((min(count, m), m), base, np.int64)
    rows[np.arange(len(rows)), np.arange(len(rows))] = 1 - base
    return rows


def _signal_corners(m: int, rng: np.random.Generator) -> np.ndarray:
    """Bit patterns ``(n, m)`` of the signal corners in the order of the module docstring.

    Built row by row up to the cap, never as an ``m x m`` table (``m`` may be 100 000).
    """
    if m <= 6:  # 2^m <= MAX_SIGNAL_CORNERS
        codes = np.arange(2**m)[:, None]
        return (codes >> np.arange(m - 1, -1, -1)[None, :]) & 1
    patterns = np.concatenate([np.zeros((1, m), np.int64), np.ones((1, m), np.int64)])
    low = _one_off(m, 0, MAX_SIGNAL_CORNERS - 2)
    high = _one_off(m, 1, MAX_SIGNAL_CORNERS - 2 - len(low))
    patterns = np.concatenate([patterns, low, high])
    seen = {row.tobytes() for row in patterns}
    extra = []
    while len(patterns) + len(extra) < MAX_SIGNAL_CORNERS:
        row = rng.integers(0, 2, m)
        if row.tobytes() not in seen:  # m > 6: 2^m > 64 corners, so a new one is always near
            seen.add(row.tobytes())
            extra.append(row)
    return np.concatenate([patterns, np.array(extra, np.int64).reshape(-1, m)])


def default_corner_count(space: SearchSpace) -> int:
    """The default phase length: signal corners + faces + as many random vertices as corners."""
    m = len(_groups(space))
    if m == 0:
        return 0
    corners = 2**m if m <= 6 else MAX_SIGNAL_CORNERS
    return 2 * corners + (min(2 * m, MAX_FACES) if m >= 2 else 0)


def check_corner_count(count: object) -> int:
    """``count`` as a phase length in ``[0, MAX_CORNERS]`` (an int, never a bool).

    Raises:
        ConfigError: ``corners must be an integer in [0, 100,000], got ...``.
    """
    if (
        isinstance(count, bool)
        or not isinstance(count, (int, np.integer))
        or not 0 <= count <= MAX_CORNERS
    ):
        raise ConfigError(f"corners must be an integer in [0, {MAX_CORNERS:,}], got {count!r}")
    return int(count)


def corner_points(space: SearchSpace, count: int, seed: Seed = 0) -> FloatArray:
    """The first ``count`` proposals of the corner phase (module docstring), ``(count, d)``.

    Args:
        space: The search space whose groups give the corners.
        count: Number of points (beyond the listed corners and faces: random vertices).
        seed: The run's seed; the points' random part is drawn from ``default_rng([_STREAM,
            seed])`` for an int (a Generator is used, and consumed, as it is).

    Raises:
        ConfigError: ``count`` is not an integer in ``[0, MAX_CORNERS]``.
    """
    count = check_corner_count(count)
    if isinstance(seed, np.random.Generator):
        rng = seed
    else:
        rng = np.random.default_rng(None if seed is None else [_STREAM, int(seed)])
    groups = _groups(space)
    m = len(groups)
    points = np.full((count, space.dim), 0.5)
    if count == 0 or m == 0:
        return points
    patterns = _signal_corners(m, rng)
    n_faces = min(2 * m, MAX_FACES) if m >= 2 else 0
    faces = np.full((n_faces, m), 0.5)  # rows 2g, 2g + 1: group g at lo, at hi
    faces[np.arange(n_faces), np.arange(n_faces) // 2] = np.arange(n_faces) % 2
    listed = np.concatenate([patterns.astype(np.float64), faces])[:count]
    for g, cols in enumerate(groups):
        points[: len(listed), cols] = listed[:, g : g + 1]
    rest = count - len(listed)
    points[len(listed) :] = rng.integers(0, 2, (rest, space.dim))
    return points
