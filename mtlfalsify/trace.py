"""Traces: named signals sampled at shared, strictly increasing timestamps.

A :class:`Trace` holds ``times`` of shape ``(T,)`` and signals of shape ``(T,)`` (one trace) or
``(B, T)`` (a batch of B traces sharing the time vector). Mixed shapes are allowed: unbatched
signals are broadcast (without copying) to the batch. Every value must be finite; the
constructor rejects NaN/inf and non-increasing timestamps with a :class:`TraceError` that
names the signal and the sample, because peers silently return wrong robustness for them.

>>> import numpy as np
>>> tr = Trace([0.0, 0.1, 0.2], {"x": [1.0, 2.0, 3.0]})
>>> len(tr), tr.batch_size, tr.names
(3, None, ('x',))
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mtlfalsify.errors import TraceError, did_you_mean

FloatArray = NDArray[np.float64]


class Trace(Mapping[str, FloatArray]):
    """Named, validated signals over a common time vector (a read-only mapping name -> array).

    Args:
        times: Timestamps, shape ``(T,)``, finite and strictly increasing, ``T >= 1``.
        signals: Mapping from signal name to samples, shape ``(T,)`` or ``(B, T)``.
        path: Where the trace came from, used in error messages.

    Raises:
        TraceError: On empty or mis-shaped arrays, non-finite values, non-increasing times,
            or batched signals with different batch sizes.
    """

    __slots__ = ("_signals", "batch_size", "path", "times")

    def __init__(
        self, times: ArrayLike, signals: Mapping[str, ArrayLike], *, path: str | None = None
    ) -> None:
        self.path = path
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise TraceError(f"times must be a non-empty 1-D array, got shape {t.shape}", path=path)
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise TraceError(f"time at sample {bad[0]} is {t[bad[0]]}", path=path)
        steps = np.flatnonzero(np.diff(t) <= 0)
        if steps.size:
            i = int(steps[0])
            raise TraceError(
                f"timestamps must be strictly increasing: sample {i + 1} has time {t[i + 1]!r} "
                f"after {t[i]!r} at sample {i}",
                path=path,
            )
        t.setflags(write=False)
        self.times: FloatArray = t
        n = t.size
        batch: int | None = None
        arrays: dict[str, FloatArray] = {}
        for name, values in signals.items():
            a = np.asarray(values, dtype=np.float64)
            if a.ndim not in (1, 2) or a.shape[-1] != n:
                raise TraceError(
                    f"signal has shape {a.shape}; expected ({n},) or (B, {n})",
                    path=path,
                    column=name,
                )
            if a.ndim == 2:
                if batch is not None and a.shape[0] != batch:
                    raise TraceError(
                        f"batch size {a.shape[0]} differs from {batch} of other signals",
                        path=path,
                        column=name,
                    )
                batch = a.shape[0]
            finite = np.isfinite(a)
            if not finite.all():
                idx = np.unravel_index(int(np.argmin(finite)), a.shape)
                where = f"sample {idx[-1]}" + (f" of trace {idx[0]}" if a.ndim == 2 else "")
                raise TraceError(f"value at {where} is {a[idx]}", path=path, column=name)
            if a is values:  # never alias (and never mutate) the caller's array
                a = a.copy()
            a.setflags(write=False)
            arrays[name] = a
        if batch is not None:
            arrays = {
                k: (np.broadcast_to(v, (batch, n)) if v.ndim == 1 else v) for k, v in arrays.items()
            }
        self._signals = arrays
        self.batch_size: int | None = batch

    # Mapping protocol -------------------------------------------------------------------
    def __getitem__(self, name: str) -> FloatArray:
        try:
            return self._signals[name]
        except KeyError:
            raise TraceError(
                f"no signal '{name}' in the trace{did_you_mean(name, self._signals)} "
                f"(signals: {', '.join(self._signals) or 'none'})",
                path=self.path,
            ) from None

    def __contains__(self, name: object) -> bool:
        # Mapping's default catches only KeyError; __getitem__ raises TraceError instead.
        return name in self._signals

    def __iter__(self) -> Iterator[str]:
        return iter(self._signals)

    def __len__(self) -> int:
        """The number of samples T (not the number of signals)."""
        return int(self.times.size)

    def __repr__(self) -> str:
        shape = f"B={self.batch_size}, " if self.batch_size is not None else ""
        return f"Trace({shape}T={len(self)}, signals={list(self._signals)})"

    @property
    def names(self) -> tuple[str, ...]:
        """The signal names, in insertion order."""
        return tuple(self._signals)

    @property
    def is_batched(self) -> bool:
        """True when the signals carry a leading batch dimension."""
        return self.batch_size is not None

    def require(self, names: frozenset[str] | set[str] | tuple[str, ...]) -> None:
        """Raise :class:`TraceError` (with a suggestion) if any of ``names`` is missing."""
        for name in sorted(names):
            if name not in self._signals:
                self[name]  # raises with suggestion

    def select(self, index: int) -> Trace:
        """Return trace ``index`` of a batch as an unbatched :class:`Trace`."""
        if self.batch_size is None:
            raise TraceError("select() needs a batched trace", path=self.path)
        return Trace(self.times, {k: v[index] for k, v in self._signals.items()}, path=self.path)
