"""Streaming sliding-window kernels: O(1) work per sample, any chunk size, compiled.

van Herk/Gil-Werman in streaming form, for an associative operation: min or max (``G``,
``F``), or the clamp composition of :mod:`mtlfalsify.semantics.until`
(``(P1, Q1) o (P2, Q2) = (max(P1, min(Q1, P2)), min(Q1, Q2))``, whose value
``RU(s, s + L - 1)`` is the P part). The pushed values are cut into blocks of the window
length L; the window ending at offset o < L - 1 of block b + 1 is the suffix of block b from
o + 1 composed with the prefix of block b + 1 up to o (o = L - 1: the whole block b + 1).
The kernel keeps the current block's raw values and running prefix and the previous block's
suffix aggregates (O(L) memory per row), updates them one pushed column at a time in a numba
kernel (:mod:`mtlfalsify.online.kernels`: one call per push, however the chunk falls across
the blocks), and yields every window the push completes. Every value is a min/max of the
same floats as the offline kernels, and min/max do not depend on the grouping, so the
results are identical.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _state(rows: int, length: int) -> FloatArray:
    """A ``(rows, length)`` kernel state, column-major: a batch's column is contiguous."""
    return np.empty((length, rows)).T


class SlidingReduce:
    """``op.reduce`` over every window of ``length`` consecutive pushed values.

    Args:
        rows: Rows (streams) of the pushed columns.
        length: The window length L in samples (>= 1).
        op: :data:`numpy.minimum` or :data:`numpy.maximum`.
    """

    def __init__(self, rows: int, length: int, op: np.ufunc) -> None:
        self.rows = rows
        self.length = length
        self.is_min = op is np.minimum
        self.raw, self.prefix, self.suffix = (_state(rows, length) for _ in range(3))
        self.counters = np.zeros(2, np.int64)  # pushed, whether a whole block has passed

    def push(self, operands: list[FloatArray]) -> FloatArray:
        """Append ``(rows, k)`` columns; return the windows they complete, in order.

        The first window returned starts at position ``pushed - L + 1`` (before the push),
        or 0 for the first ones.
        """
        from mtlfalsify.online.kernels import push_reduce  # (numba loads on first use)

        values = operands[0]
        out = _state(self.rows, values.shape[1])
        count = push_reduce(
            values, self.raw, self.prefix, self.suffix, self.counters, self.is_min, out
        )
        return out[:, :count]


class SlidingUntil:
    """``RU(s, s + L - 1) = max_j min(psi_j, min_{s <= k < j} phi_k)`` for every window.

    Push ``[psi, phi]`` columns: the clamps ``f_j(x) = max(psi_j, min(phi_j, x))``.
    """

    def __init__(self, rows: int, length: int) -> None:
        self.rows = rows
        self.length = length
        self.state = tuple(_state(rows, length) for _ in range(6))  # raw, prefix, suffix: P, Q
        self.counters = np.zeros(2, np.int64)

    def push(self, operands: list[FloatArray]) -> FloatArray:
        """As :meth:`SlidingReduce.push`, for ``operands = [psi, phi]``."""
        from mtlfalsify.online.kernels import push_until

        psi, phi = operands
        out = _state(self.rows, psi.shape[1])
        count = push_until(psi, phi, *self.state, self.counters, out)
        return out[:, :count]
