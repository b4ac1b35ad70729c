"""The samples the per-sample path has taken and the chunk engine has not: one growing table.

The per-sample engines (:mod:`mtlfalsify.online.fast`, :mod:`mtlfalsify.online.compiled`)
answer at every sample; the chunk engine (:mod:`mtlfalsify.online.nodes`), which answers the
queries (RoSI, status) and every path the fast engines do not run, takes their samples later,
as one chunk. :class:`KeptSamples` holds them in between: row ``k`` of :attr:`table` is the
absolute sample ``base + k``, its time and then each signal's value (``rows`` values per
signal: 1 for one stream, B for a batch). Appending a row is one write per column; the
table doubles when full, and :meth:`forget` drops the rows before a given sample (moving
the rest to the front), so keeping the samples of a window costs O(1) amortised per sample.

The compiled step (:mod:`mtlfalsify.online.stepper`) appends rows itself: the count lives in
:attr:`meta` and the table's address in the step's header, which :meth:`publish` rewrites
whenever the table moves.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: :attr:`KeptSamples.meta` columns: rows kept, and the count at which the owner acts.
COUNT, LIMIT = range(2)


class KeptSamples:
    """Kept samples ``[base, base + count)``: times and signal values, one row each.

    Args:
        signals: The signal names, in column order.
        rows: Values per signal and sample (1, or B for a batch).
        limit: The count at which :attr:`due` turns true (the owner forgets or syncs).
    """

    def __init__(self, signals: tuple[str, ...], rows: int, limit: int) -> None:
        self.signals = signals
        self.rows = rows
        self.base = 0
        self.meta = np.zeros(2, np.int64)
        self.meta[LIMIT] = limit
        self.table = np.empty((min(limit, 64), 1 + len(signals) * rows))
        self.header: NDArray[np.int64] | None = None  # the compiled step's, if any
        self.slot = 0  # where the table's address and size go in the header

    @property
    def count(self) -> int:
        """Rows kept."""
        return int(self.meta[COUNT])

    @property
    def due(self) -> bool:
        """Whether the count has reached the limit."""
        return bool(self.meta[COUNT] >= self.meta[LIMIT])

    def publish(self) -> None:
        """Write the table's address and capacity into the compiled step's header."""
        if self.header is not None:
            table = self.table
            self.header[self.slot : self.slot + 3] = (table.ctypes.data, *table.shape)

    def reserve(self, extra: int) -> None:
        """Make room for ``extra`` more rows (the table doubles until they fit)."""
        count = self.count
        capacity = self.table.shape[0]
        if count + extra <= capacity:
            return
        while capacity < count + extra:
            capacity *= 2
        table = np.empty((capacity, self.table.shape[1]))
        table[:count] = self.table[:count]
        self.table = table
        self.publish()

    def append(self, time: float, sample: dict) -> None:
        """Keep one sample (values: floats, or ``(B,)`` arrays for a batch)."""
        self.reserve(1)
        row = self.table[self.count]
        row[0] = time
        rows = self.rows
        for j, name in enumerate(self.signals):
            row[1 + j * rows : 1 + (j + 1) * rows] = sample[name]
        self.meta[COUNT] += 1

    def extend(self, times: FloatArray, chunk: dict[str, FloatArray]) -> None:
        """Keep a chunk of one stream: ``times`` ``(K,)``, each signal ``(K,)``."""
        self.reserve(times.size)
        count = self.count
        rows = self.table[count : count + times.size]
        rows[:, 0] = times
        for j, name in enumerate(self.signals):
            rows[:, 1 + j] = chunk[name]
        self.meta[COUNT] += times.size

    def skip(self, count: int) -> None:
        """Keep none of the next ``count`` samples (all before the first one still needed)."""
        assert not self.count, "skip only with no rows kept"
        self.base += count

    def forget(self, before: int, limit: int) -> None:
        """Drop the samples before absolute sample ``before``; the next limit is ``limit`` more.

        The kept rows move to the front of the table (a copy of what is kept: O(window)).
        """
        count = self.count
        drop = min(max(before - self.base, 0), count)
        if drop:
            self.table[: count - drop] = self.table[drop:count]
            self.base += drop
            count -= drop
            self.meta[COUNT] = count
        self.meta[LIMIT] = count + limit

    def take(self, limit: int) -> tuple[FloatArray, dict[str, FloatArray]]:
        """Every kept sample as a chunk (times, signals ``(K,)`` or ``(B, K)``); none remain.

        Args:
            limit: The count at which :attr:`due` next turns true.
        """
        count, rows = self.count, self.rows
        table = self.table[:count]
        times = table[:, 0].copy()
        chunk = {}
        for j, name in enumerate(self.signals):
            values = table[:, 1 + j * rows : 1 + (j + 1) * rows]
            chunk[name] = values[:, 0].copy() if rows == 1 else np.ascontiguousarray(values.T)
        self.base += count
        self.meta[COUNT] = 0
        self.meta[LIMIT] = limit
        return times, chunk
