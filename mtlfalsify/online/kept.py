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

from collections.abc import Mapping
from typing import Any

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
        batched: Samples of a batch (``(B,)`` arrays, B possibly 1), not of one stream.
    """

    def __init__(
        self, signals: tuple[str, ...], rows: int, limit: int, batched: bool = False
    ) -> None:
        self.signals = signals
        self.rows = rows
        self.batched = batched
        self._columns = tuple((1 + j, name) for j, name in enumerate(signals))  # (one stream)
        self.base = 0
        self.meta = np.zeros(2, np.int64)
        self._meta = memoryview(self.meta)  # (Python ints in and out, without numpy scalars)
        self._meta[LIMIT] = limit
        self.header: NDArray[np.int64] | None = None  # the compiled step's, if any
        self.slot = 0  # where the table's address and size go in the header
        self._place(np.empty((min(limit, 64), 1 + len(signals) * rows)))

    @property
    def count(self) -> int:
        """Rows kept."""
        return self._meta[COUNT]

    @property
    def due(self) -> bool:
        """Whether the count has reached the limit."""
        meta = self._meta
        return meta[COUNT] >= meta[LIMIT]

    def __getstate__(self) -> dict:
        """The state without the memoryviews (remade by :meth:`__setstate__`)."""
        state = self.__dict__.copy()
        del state["_meta"], state["_rows"]
        return state

    def __setstate__(self, state: dict) -> None:
        """:meth:`__getstate__`'s state, with the views remade over its own arrays."""
        self.__dict__.update(state)
        self._meta = memoryview(self.meta)
        self._rows = memoryview(self.table)

    def _place(self, table: FloatArray) -> None:
        """Keep the rows in ``table`` from now on (a memoryview for one-row writes)."""
        self.table = table
        self._rows = memoryview(table)
        self._capacity = table.shape[0]
        self.publish()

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
        self._place(table)

    def append(self, time: float, sample: Mapping[str, Any]) -> bool:
        """Keep one sample (values: floats, or ``(B,)`` arrays for a batch).

        Returns:
            :attr:`due` after it.
        """
        meta = self._meta
        count = meta[COUNT]
        if count == self._capacity:
            self.reserve(1)
        rows = self.rows
        if not self.batched:  # (floats: through the memoryview, one store each)
            table = self._rows
            table[count, 0] = time
            for column, name in self._columns:
                table[count, column] = sample[name]
        else:
            row = self.table[count]
            row[0] = time
            for j, name in enumerate(self.signals):
                row[1 + j * rows : 1 + (j + 1) * rows] = sample[name]
        meta[COUNT] = count + 1
        return count + 1 >= meta[LIMIT]

    def extend(self, times: FloatArray, chunk: dict[str, FloatArray]) -> None:
        """Keep a chunk of one stream: ``times`` ``(K,)``, each signal ``(K,)``."""
        assert not self.batched, "a batch keeps its samples one at a time"
        self.reserve(times.size)
        count = self.count
        rows = self.table[count : count + times.size]
        rows[:, 0] = times
        for j, name in enumerate(self.signals):
            rows[:, 1 + j] = chunk[name]
        self._meta[COUNT] = count + times.size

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
            self._meta[COUNT] = count
        self._meta[LIMIT] = count + limit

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
            chunk[name] = np.ascontiguousarray(values.T) if self.batched else values[:, 0].copy()
        self.base += count
        self._meta[COUNT] = 0
        self._meta[LIMIT] = limit
        return times, chunk
