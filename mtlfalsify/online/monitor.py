"""Online (streaming) robustness monitoring: :class:`OnlineMonitor`.

Samples arrive one at a time (:meth:`OnlineMonitor.update`) or in chunks
(:meth:`OnlineMonitor.update_many`), for one stream or a batch of B streams in lockstep;
each call returns the verdicts that became final. Concatenated, the verdicts of a stream
equal ``robustness_signal`` of the whole trace exactly, whatever the chunking
(:mod:`mtlfalsify.online.nodes` explains why); :meth:`OnlineMonitor.finish` ends the stream and
returns the rest under the offline truncated-window semantics. :meth:`OnlineMonitor.interval`
bounds the robustness still pending (RoSI) and :meth:`OnlineMonitor.status` gives the eager
verdict of the spec at its first sample.

>>> from mtlfalsify import parse
>>> monitor = parse("G[0, 2] (x > 0)").online()
>>> monitor.delay
2.0
>>> [len(monitor.update(t, x=v)) for t, v in enumerate([3.0, 1.0, 2.0, 5.0])]
[0, 0, 0, 1]
>>> monitor.finish().robustness
array([1., 2., 5.])
"""

from __future__ import annotations

import dataclasses
import functools
import keyword
import math
import re
import reprlib
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mtlfalsify.errors import ConfigError, SpecSemanticError, TraceError, did_you_mean
from mtlfalsify.online import fast as fast_path
from mtlfalsify.online.compile import build_nodes, future_horizon
from mtlfalsify.online.kept import KeptSamples
from mtlfalsify.online.nodes import Atom, Bounds, Node, Stream
from mtlfalsify.semantics._common import check_until_variant
from mtlfalsify.semantics.plan import Plan, UnsupportedKind, as_plan
from mtlfalsify.syntax import ast

if TYPE_CHECKING:
    from mtlfalsify.online.stepper import Stepper

__all__ = ["OnlineMonitor", "RobustnessInterval", "Verdicts"]

FloatArray = NDArray[np.float64]

#: Samples the per-sample fast path takes before it feeds them to the chunk engine
#: (:func:`mtlfalsify.online.fast.build`), for one stream and for a batch.
SYNC_BLOCK = 4096
SYNC_BLOCK_BATCH = 512

#: The largest ``block`` and ``batch`` a monitor takes, and the largest stage (``batch *
#: block`` values per signal, allocated when the monitor is built: 80 MB at the limit).
MAX_BLOCK = 1_000_000
MAX_BATCH = 1_000_000
MAX_STAGE = 10_000_000

#: The classes of a time or value that the compiled per-sample path takes as they are (a
#: memoryview of float64 slots converts each as ``np.asarray(value, np.float64)`` does); any
#: other takes the checked path (:func:`_real`), which refuses or converts it.
_NUMBERS = frozenset(
    (int, np.float64, np.float32, np.float16, *(np.dtype(code).type for code in "bhilqBHILQ"))
)

#: The native float64 dtype (one object: ``is`` instead of a comparison that converts).
_FLOAT64 = np.dtype(np.float64)

#: What :meth:`OnlineMonitor.status` answers.
STATUSES = ("violated", "satisfied", "open")


@dataclass(frozen=True, slots=True)
class Verdicts:
    """Final robustness values: ``robustness[..., k]`` is the value at ``times[k]``.

    Attributes:
        times: Sample times, shape ``(K,)``.
        robustness: Shape ``(K,)``, or ``(B, K)`` for a batch of B streams.
    """

    times: FloatArray
    robustness: FloatArray

    def __len__(self) -> int:
        return int(self.times.size)


@dataclass(frozen=True)
class RobustnessInterval:
    """Robust satisfaction intervals: bounds on robustness values not final yet.

    Attributes:
        times: The pending sample times, shape ``(K,)``.
        lo: Lower bounds, ``(K,)`` or ``(B, K)``.
        hi: Upper bounds, same shape.
        start: ``(lo, hi)`` at the first sample (the spec's verdict): floats, or ``(B,)``
            arrays; equal once that value is final, ``(-inf, inf)`` before any sample.
    """

    times: FloatArray
    lo: FloatArray
    hi: FloatArray
    start: tuple[float | FloatArray, float | FloatArray]


class OnlineMonitor:
    """Streaming robustness of one formula over one stream or B streams in lockstep.

    Build it with :meth:`mtlfalsify.Spec.online`. Memory is O(window): a node keeps only the
    values its parents can still read (unbounded future operators keep their pending
    samples until :meth:`finish`, since their values depend on the whole stream).

    Args:
        formula: A resolved formula, or its plan for ``until`` (as :meth:`Spec.online` passes).
        batch: None for one stream (scalar samples), or B for B streams (``(B,)`` samples),
            at most :data:`MAX_BATCH`.
        until: The until/since variant.
        name: The spec's name, for error messages.
        block: :meth:`update` evaluates the samples this many at a time: verdicts come up to
            ``block - 1`` samples after they are final, at much less cost per sample (the
            queries and :meth:`update_many` evaluate what is staged first). At most
            :data:`MAX_BLOCK`, and ``batch * block`` at most :data:`MAX_STAGE`.
        boolean: Stream the Boolean semantics instead: values exactly +1 (the formula holds,
            ``satisfaction_signal``) or -1, empty windows included (``G`` over one holds,
            ``F`` fails); RoSI bounds coded the same way. E.g. to decide a robustness of 0.

    Samples: a time or (one stream) a value is an ``int``, a ``float`` or a numpy integer or
    floating scalar (or a 0-d array of one); a batch value is one of those (the same for
    every stream) or a ``(B,)`` numeric array; a chunk is numeric arrays (or lists of
    numbers). Anything else -- strings, bytes, ``bool``, complex, ``datetime64``, a
    1-element list for a scalar, an int too large for a float -- is a :class:`TraceError`
    naming it, as is a non-finite value.

    Raises:
        ConfigError: ``block`` or ``batch`` is not a positive int or exceeds its limit
            (:data:`MAX_BLOCK`, :data:`MAX_BATCH`, :data:`MAX_STAGE`); ``until`` is unknown.

    Attributes:
        delay: The formula's future horizon in time units: the verdict at time t is final
            once a sample later than ``t + delay`` has arrived (``inf``: no time bound; an
            unbounded future operator's verdicts come at :meth:`finish`, those of a
            ``next`` over a future operand as the samples they read arrive).
        signals: The signal names every sample must carry.
        plan: The formula's plan (:func:`mtlfalsify.semantics.plan.lower`), which every
            engine of the monitor is built from: one node per distinct sub-formula.
    """

    def __init__(
        self,
        formula: ast.Formula | Plan,
        *,
        batch: int | None = None,
        until: str = "strict",
        name: str = "spec",
        block: int = 1,
        boolean: bool = False,
    ) -> None:
        block = _count("block", block, MAX_BLOCK)
        batch = None if batch is None else _count("batch", batch, MAX_BATCH)
        if block * (batch or 1) > MAX_STAGE:
            raise ConfigError(
                f"batch * block must be at most {MAX_STAGE:,} (the stage holds that many values "
                f"per signal), got {batch} * {block}"
            )
        if not isinstance(boolean, (bool, np.bool_)):
            raise ConfigError(f"boolean must be True or False, got {_shown(boolean)}")
        boolean = bool(boolean)
        self.until = check_until_variant(until)
        self.batch = batch
        self.name = name
        plan = as_plan(formula, self.until)  # every engine below builds from it (lowered once)
        self.formula = plan.formula
        self.plan = plan
        self.signals = tuple(sorted(plan.signals))
        self.delay = future_horizon(plan)
        rows = batch or 1
        self.boolean = boolean
        self._stream = Stream(rows)
        self._emitted = 0
        # root verdicts returned so far (by any path; the compiled step counts its own)
        self._counts = np.zeros(1, np.int64)
        # (Python ints, not numpy scalars; arg-type: numpy's stubs give ndarray the buffer
        # protocol on Python >= 3.12 only, and the check targets 3.10)
        self._count_view = memoryview(self._counts)  # type: ignore[arg-type]
        self._first: FloatArray | None = None  # root value at sample 0, once final
        self._last_time = -math.inf
        # update() stages samples and evaluates them ``block`` at a time
        self.block = block
        # per-sample fast path (block 1): verdicts at once; the chunk engine follows in blocks
        self._fast: Any = None  # (compiled.CompiledEngine or fast.FastEngine: duck-typed)
        if block == 1 and not boolean:
            self._fast = _fast_engine(plan, rows, self.until, batch is not None)
        self._sync_block = SYNC_BLOCK if batch is None else SYNC_BLOCK_BATCH
        # lazy: a formula without past operators reads no sample before its pending ones, so
        # the chunk engine can start late from the samples [_kept.base, n) (at absolute index
        # _offset); until then the fast path runs alone and keeps only those samples
        self._lazy = self._fast is not None and not plan.reads_past
        self._built = False  # (the chunk engine's nodes: a lazy monitor builds them when used)
        if not self._lazy:
            self._build_chunk_engine()
        self._offset = 0
        # the samples the fast path took, for the chunk engine (from absolute sample base)
        self._kept = KeptSamples(self.signals, rows, self._sync_block, batched=batch is not None)
        self._fast_last = -math.inf  # (the Python nodes'; the compiled engine knows its own)
        # the compiled engine's per-sample call (made at its first sample or chunk)
        self._stepper: Stepper | None = None
        self._staged = 0
        self._stage_times = np.empty(block)
        self._stage = {name: np.empty((rows, block)) for name in self.signals}
        self._empty = self._nothing()
        for array in (self._empty.times, self._empty.robustness):
            array.flags.writeable = False
        self._pending = self._empty  # verdicts of a flush not yet returned (else _empty)

    def __repr__(self) -> str:
        return f"OnlineMonitor({self.name!r}, batch={self.batch!r}, until={self.until!r})"

    def _build_chunk_engine(self) -> None:
        """Build the chunk engine's nodes (:func:`~mtlfalsify.online.compile.build_nodes`).

        A lazy monitor (a per-sample engine and no past operators) starts without them and
        builds them when the chunk engine is first used (:meth:`_flush`, :meth:`_ingest`):
        most streams never need them, and they were a third of what building a monitor cost.
        """
        try:
            nodes = build_nodes(self.plan, self._stream.rows, self.until, self.boolean)
        except UnsupportedKind as error:
            raise _refused(self.plan, error, self.name) from None
        self._nodes = nodes
        self._root = nodes[-1]
        self._atoms = [node for node in nodes if isinstance(node, Atom)]
        parents: dict[int, list[Node]] = {id(node): [] for node in nodes}
        for node in nodes:
            for child in node.children:
                parents[id(child)].append(node)
        self._parents = parents
        self._readers = [(node, parents[id(node)]) for node in nodes]
        self._built = True

    def __getstate__(self) -> dict[str, Any]:
        """The state without the compiled call: a copy makes its own at its next sample."""
        state = self.__dict__.copy()
        state.pop("update", None)  # (the function bound to this monitor's arrays)
        state["_stepper"] = None
        del state["_count_view"]  # (memoryviews neither copy nor pickle: remade)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """:meth:`__getstate__`'s state, with the views remade over its own arrays."""
        self.__dict__.update(state)
        self._count_view = memoryview(self._counts)  # type: ignore[arg-type]  # (as __init__)

    @property
    def _delivered(self) -> int:
        """Root verdicts returned so far, by any path."""
        return self._count_view[0]

    @_delivered.setter
    def _delivered(self, count: int) -> None:
        self._count_view[0] = count

    # ------------------------------------------------------------------ feeding

    def update(self, time: float, **signals: ArrayLike) -> Verdicts:
        """Feed one sample (scalars, or ``(B,)`` arrays for a batch); return new final verdicts.

        Raises:
            TraceError: A missing signal, a time or value that is not a number (see the class
                docstring: a string, a bool, a 1-element list, ...), a non-finite value or
                time, a time not after the previous one, or non-finite arithmetic; the
                monitor is left unchanged.
        """
        fast = self._fast
        if fast is not None:
            if fast.compiled:  # (the first sample, or a caller holding this bound method)
                if self._stepper is None:
                    return self._update_converted(time, signals)
                shadow: Verdicts = self.__dict__["update"](time, **signals)
                return shadow
            if self.batch is None:
                return self._update_scalar(time, signals)
            return self._update_fast(time, signals)
        self._check_open()
        if self.block == 1:
            t, sample = self._sample(time, signals, self._last_time)
            if self.batch is None:
                chunk = {name: np.array([value]) for name, value in sample.items()}
            else:  # ((B, 1), or (1, 1) for a scalar: the same for every stream)
                chunk = {name: np.reshape(value, (-1, 1)) for name, value in sample.items()}
            return self.update_many(np.array([t]), chunk)
        self._stage_sample(time, signals)
        if self._staged == self.block:
            self._flush()
        return self._deliver(self._nothing())

    def _update_fast(self, time: float, signals: Mapping[str, Any]) -> Verdicts:
        """:meth:`update` through the fast nodes (:mod:`mtlfalsify.online.fast`).

        The sample is validated as :meth:`update_many` would; anything unusual (a bad value,
        an unexpected type, non-finite arithmetic) goes to :meth:`_update_slow`, which raises
        the located error or takes the sample on the chunk path. The sample is also kept for
        the chunk engine, which takes the kept samples as one chunk every
        :data:`SYNC_BLOCK` samples (and before any other call).
        """
        fast = self._fast
        t = time
        if t.__class__ is not float:
            if not _is_real_scalar(t):  # (strings, bools, ...: the located error)
                return self._update_slow(time, signals)
            try:
                t = float(time)
            except OverflowError:
                return self._update_slow(time, signals)
        if not t > self._fast_last or t - t != 0.0:
            return self._update_slow(time, signals)
        sample = {}
        batch = self.batch
        for name in self.signals:
            value: Any = signals.get(name)
            if batch is None:
                if value.__class__ is not float:
                    kind = value.__class__
                    if kind is not int and kind is not np.float64:
                        return self._update_slow(time, signals)
                    try:
                        value = float(value)
                    except OverflowError:  # (an int too large: the located error)
                        return self._update_slow(time, signals)
                if value - value != 0.0:
                    return self._update_slow(time, signals)
            else:
                if (
                    value.__class__ is not np.ndarray
                    or value.shape != (batch,)
                    or value.dtype != np.float64
                ):
                    return self._update_slow(time, signals)
                value = value.copy()  # the nodes keep it; the caller may reuse the array
                total = float(value.sum())  # finite iff every value is (else inf or nan) ...
                if total - total != 0.0 and not np.isfinite(value).all():  # ... or overflow
                    return self._update_slow(time, signals)
            sample[name] = value
        try:
            for atom in fast.atoms:
                atom.evaluate(sample, t)
        except TraceError:
            return self._update_slow(time, signals)
        fast.sample = sample
        # ---- valid: keep it for the chunk engine, then step the fast nodes
        due = self._kept.append(t, sample)
        self._fast_last = t
        out = fast.step(t)
        verdicts = self._fast_verdicts(out) if out else self._empty
        return self._after_fast_step(verdicts, due)

    def _update_scalar(self, time: float, signals: Mapping[str, Any]) -> Verdicts:
        """:meth:`_update_fast` for one stream, with Python floats only (the common case)."""
        fast = self._fast
        t = time
        if t.__class__ is not float or not t > self._fast_last or t - t != 0.0:
            return self._update_fast(time, signals)
        for name in self.signals:
            value = signals.get(name)
            if value.__class__ is not float or value - value != 0.0:
                return self._update_fast(time, signals)
        try:
            for atom in fast.atoms:
                atom.evaluate(signals, t)
        except TraceError:
            return self._update_slow(time, signals)
        fast.sample = signals
        due = self._kept.append(t, signals)
        self._fast_last = t
        out = fast.step(t)
        verdicts = self._empty
        if out:
            first = fast.root.done - 1
            delivered = self._count_view  # (the _delivered property, without its calls)
            if len(out) == 1 and first >= delivered[0] and first:  # the steady state
                times, values = np.empty(1), np.empty(1)
                times[0] = fast.time_at(first)
                values[0] = out[0]
                delivered[0] = first + 1
                verdicts = _verdicts(times, values)
            else:
                verdicts = self._fast_verdicts(out)
        return self._after_fast_step(verdicts, due)

    def _update_converted(self, time: object, signals: Mapping[str, object]) -> Verdicts:
        """:meth:`update` on the compiled engine, for a sample its inline path did not take.

        (A time or value of another type, a missing signal, an int too large, or the first
        sample: validated as the chunk path does -- a bad one raises the located error and
        nothing is taken -- then taken as floats.)
        """
        stepper = self._compiled_stepper()
        if stepper.numpy_first is None:  # (the stream's first sample: its kinds go first)
            values = (time, *(signals.get(name) for _, name in stepper.named))
            stepper.numpy_first = tuple(value.__class__ is np.float64 for value in values)
            self._enter_compiled(stepper)
        t, sample = self._sample(time, signals, self._fast_time())
        return self.update(t, **sample)

    def _fast_time(self) -> float:
        """The time of the per-sample engine's latest sample (the compiled one knows its own)."""
        fast = self._fast
        if fast is not None and fast.compiled:
            from mtlfalsify.online.stepper import last_time  # (loaded with the engine's kernels)

            return last_time(fast)
        return self._fast_last

    def _compiled_stepper(self) -> Stepper:
        """The compiled engine's per-sample call, made on first use (it loads numba).

        From then on :meth:`update` is :func:`_compiled_update`'s function for this monitor.
        """
        stepper = self._stepper
        if stepper is None:
            from mtlfalsify.online.stepper import Stepper  # (numba: a compiled formula's)

            stepper = Stepper(self._fast, self._kept, self._counts)
            self._enter_compiled(stepper)
        return stepper

    def _enter_compiled(self, stepper: Stepper) -> None:
        self._stepper = stepper
        # (shadows the method: see there; mypy refuses assigning to a method)
        self.update = _compiled_update(self, stepper)  # type: ignore[method-assign]

    def _other_verdicts(self, count: int) -> Verdicts:
        """The verdicts of the compiled step's ``count`` new root values (not the steady state)."""
        fast = self._fast
        assert self._stepper is not None  # (called by the compiled engine's update)
        self._stepper.settle()
        return self._fast_verdicts(fast.values_between(fast.done - count, fast.done))

    def _derive(self, stepper: Stepper, signals: Mapping[str, object], mixed: bool) -> bool:
        """Write the arithmetic atoms' values into their slots (over the floats of the slots).

        Returns:
            False where an atom's value is not finite there (the sample offline rejects).
        """
        slots = stepper.slots
        if mixed:  # (ints or numpy numbers: the atoms compute over the floats they became)
            signals = {name: slots[j] for j, name in stepper.named}
        for j, compute in stepper.derived:
            value = compute(signals)  # type: ignore[misc]  # (derived atoms are compiled)
            if value is None:
                return False
            slots[j] = value
        return True

    def _after_step(self, code: int, time: float, signals: Mapping[str, Any]) -> Verdicts:
        """The compiled step answered ``code``: a count of new root values, or a refusal.

        (Both per-sample updates, the generated Python one and the C one, hand these answers
        here; the steady state and "nothing new" they answer themselves.)
        """
        if code < 0:
            return self._step_refused(code, time, signals)
        verdicts = self._other_verdicts(code)
        if self._pending is not self._empty:
            return self._deliver(verdicts)
        return verdicts

    def _step_refused(self, code: int, time: float, signals: Mapping[str, Any]) -> Verdicts:
        """The compiled step took nothing (``code``): make room and take it, or raise.

        Raises:
            TraceError: The sample is invalid (a time not after the last, a non-finite
                value): the located error, nothing taken.
        """
        stepper = self._stepper
        assert stepper is not None  # (called by the compiled engine's update)
        if code == stepper.GROW:
            stepper.grow()
        elif code == stepper.KEPT_FULL:
            kept = self._kept
            if not kept.due:  # (the table is full before the limit: it doubles)
                kept.reserve(1)
            elif self._lazy:
                self._forget_kept()
            else:
                self._flush()
        else:  # (INVALID: the validation raises the located error)
            self._sample(time, signals, self._fast_time())
            return self._update_slow(time, signals)
        return self.update(time, **signals)

    def _after_fast_step(self, verdicts: Verdicts, due: bool) -> Verdicts:
        """Trim the fast nodes, hand kept samples to the chunk engine when ``due``, deliver."""
        self._fast.maybe_trim()
        if due:
            self._forget_kept() if self._lazy else self._flush()
        if self._pending is not self._empty:
            return self._deliver(verdicts)
        return verdicts

    def _fast_verdicts(self, out: Any) -> Verdicts:
        """The verdicts of the fast path's new values ``out`` not returned yet.

        (A list of the Python nodes' values, or an array of the compiled engine's.)
        """
        fast = self._fast
        if self._stepper is not None:
            self._stepper.settle()
        count = len(out)
        first = fast.root.done - count
        if first < self._delivered:  # (already returned by the chunk engine)
            out = out[self._delivered - first :]
            first = self._delivered
            count = len(out)
        if not count:
            return self._empty
        values = np.array(out) if self.batch is None else np.stack(out, axis=1)
        if first == 0:
            self._first = np.array(values[..., 0], ndmin=1)
        self._delivered = first + count
        return _verdicts(np.array(fast.times_between(first, first + count)), values)

    def _forget_kept(self) -> None:
        """Lazy mode: drop the kept samples before the first pending one (amortised O(1))."""
        self._kept.forget(self._delivered, self._sync_block)

    def _sync(self) -> None:
        """Feed the samples the fast path kept to the chunk engine, as one chunk."""
        times, chunk = self._kept.take(self._sync_block)
        self._pending = _joined(self._pending, self._ingest(times, chunk))

    def _leave_fast(self) -> None:
        """The per-sample engines stop (the chunk engine has every sample, or the stream ended)."""
        self._fast_last = self._fast_time()
        if self._stepper is not None:
            del self.update  # (the method again)
        self._fast = self._stepper = None

    def _update_slow(self, time: float, signals: Mapping[str, Any]) -> Verdicts:
        """One sample on the chunk path, after syncing the chunk engine.

        Raises for a bad sample (the fast path stays on), or takes the sample (the fast
        nodes are then behind: the fast path ends).
        """
        self._check_open()
        self._flush()
        fast, stepper = self._fast, self._stepper
        self._leave_fast()
        try:
            out = self.update(time, **signals)
        except BaseException:  # (a TraceError; anything else must not lose the fast path)
            self._fast = fast
            if stepper is not None:
                self._enter_compiled(stepper)
            raise
        return out

    def _stage_sample(self, time: float, signals: Mapping[str, ArrayLike]) -> None:
        """Validate one sample (as :meth:`update_many` does) and copy it into the stage."""
        previous = float(self._stage_times[self._staged - 1]) if self._staged else self._last_time
        t, sample = self._sample(time, signals, previous)
        column = self._staged
        for name, value in sample.items():
            self._stage[name][:, column] = value
        self._stage_times[column] = t
        self._staged += 1

    def _sample(
        self, time: object, signals: Mapping[str, object], previous: float
    ) -> tuple[float, dict[str, Any]]:
        """One sample of :meth:`update`, validated: its time and its values.

        Values are floats for one stream, floats or ``(B,)`` float64 arrays for a batch.

        Raises:
            TraceError: A time or value that is not a number (see the class docstring), not
                finite, a time not after ``previous``, a missing signal, a mis-shaped value.
        """
        where = f"spec '{self.name}'"
        t = _real(time, where, "sample time")
        if not math.isfinite(t) or not t > previous:
            self._raise_for_times(np.array([t]), previous, where)
        sample: dict[str, float | FloatArray] = {}
        for name in self.signals:
            if name not in signals:
                hint = did_you_mean(name, [str(key) for key in signals])
                raise TraceError(f"{where}: the sample lacks signal '{name}'{hint}")
            value = signals[name]
            at = f" at time {_number_text(t)}"
            v: float | FloatArray
            if self.batch is None or _is_real_scalar(value) or not hasattr(value, "__len__"):
                v = _real(value, where, "value", at=at, column=name)
                if not math.isfinite(v):
                    raise TraceError(
                        f"{where}: value {_number_text(v)} at time {_number_text(t)} is not finite",
                        column=name,
                    )
            elif isinstance(value, (str, bytes, bytearray, memoryview)):
                v = _real(value, where, "value", at=at, column=name)  # (the scalar's message)
            else:
                array = _real_array(value, where, f"values{at}", column=name)
                if array.shape != (self.batch,):
                    raise TraceError(
                        f"{where}: value at time {_number_text(t)} has shape {array.shape}, "
                        f"expected ({self.batch},) (one value per stream) or a scalar",
                        column=name,
                    )
                finite = np.isfinite(array)
                if not finite.all():
                    k = int(np.argmin(finite))
                    raise TraceError(
                        f"{where}: value {_number_text(array[k])} of stream {k} at time "
                        f"{_number_text(t)} is not finite",
                        column=name,
                    )
                v = array.copy()  # (the caller may reuse its array)
            sample[name] = v
        return t, sample

    def _flush(self) -> None:
        """Evaluate the staged samples; their verdicts wait in ``_pending`` for delivery.

        Raises:
            TraceError: Non-finite arithmetic at a staged sample; the samples before it are
                taken, that one and the later staged ones are dropped.
        """
        if not self._built:
            self._build_chunk_engine()
        if self._lazy:  # start the chunk engine at the first kept sample
            self._lazy = False
            self._offset = self._kept.base
        if self._kept.count:
            self._sync()
        count, self._staged = self._staged, 0
        if not count:
            return
        times = self._stage_times[:count].copy()
        chunk = {name: values[:, :count].copy() for name, values in self._stage.items()}
        if self.batch is None:
            chunk = {name: values[0] for name, values in chunk.items()}
        try:
            self._pending = _joined(self._pending, self._ingest(times, chunk))
        except TraceError:
            for k in range(count):  # take the samples before the offending one
                one = {name: values[..., k : k + 1] for name, values in chunk.items()}
                self._pending = _joined(self._pending, self._ingest(times[k : k + 1], one))
            raise

    def _deliver(self, verdicts: Verdicts) -> Verdicts:
        """``verdicts`` preceded by any that an earlier flush left pending."""
        pending, self._pending = self._pending, self._empty
        return _joined(pending, verdicts)

    def _nothing(self) -> Verdicts:
        empty = np.empty(0)
        return Verdicts(empty, empty if self.batch is None else np.empty((self.batch, 0)))

    def update_many(self, times: ArrayLike, signals: Mapping[str, ArrayLike]) -> Verdicts:
        """Feed a chunk: ``times`` ``(K,)``, signals ``(K,)`` (or ``(B, K)`` for a batch).

        Raises:
            TraceError: As :meth:`update`, or ``signals`` is not a mapping, or an array is
                mis-shaped or ragged; nothing of the chunk is taken on error.
        """
        self._check_open()
        times = _real_array(times, f"spec '{self.name}'", "times")
        if times.ndim != 1:  # (before any path changes state)
            raise TraceError(f"spec '{self.name}': times must be 1-D, got shape {times.shape}")
        if not isinstance(signals, Mapping):
            raise TraceError(
                f"spec '{self.name}': signals must be a mapping of signal names to values, "
                f"got {_shown(signals)}"
            )
        fast = self._fast
        # (an unbounded future formula returns nothing before finish(): its chunks take the
        # chunk engine, which then holds the stream once, not the rings and the kept table)
        if fast is not None and fast.compiled and self.delay < math.inf:
            return self._update_many_compiled(times, signals)
        self._flush()
        self._leave_fast()  # chunks go to the chunk engine from now on (it is in step)
        return self._deliver(self._ingest(times, signals))

    def _update_many_compiled(
        self, times: FloatArray, signals: Mapping[str, ArrayLike]
    ) -> Verdicts:
        """:meth:`update_many` through the compiled engine, which stays on (one call a chunk).

        The chunk is validated as the chunk engine would (nothing taken on error) and kept
        for it, as the per-sample path keeps its samples (lazily: only those not returned).
        """
        fast, stepper = self._fast, self._stepper
        if stepper is not None:
            stepper.settle()
        last = self._fast_time()
        chunk = {}
        for name in fast.signals:  # the common case in one compiled pass (fast.valid_chunk)
            values: Any = signals.get(name)
            if values.__class__ is not np.ndarray or values.dtype is not _FLOAT64:
                try:  # (anything unusual: the chunk engine's validation names it)
                    values = _real_array(values, "", "")
                except TraceError:
                    break
            if values.shape != times.shape:
                break
            chunk[name] = values
        stacked = None
        if len(chunk) == 1 and values.flags.writeable:  # (a view: the kernels read rows)
            stacked = values[None]
        elif len(chunk) == len(fast.signals):
            stacked = np.stack(list(chunk.values()))
        if stacked is None or not fast.valid_chunk(times, last, stacked):
            chunk = self._validate(times, signals, last)  # (raises, located)
            stacked = np.stack([chunk[name] for name in fast.signals])
        if not times.size:
            return self._deliver(self._empty)
        if fast.offline_atoms:  # the derived rows, by the offline atoms (raises, located)
            derived = self._evaluate_atoms(chunk, times, fast.offline_atoms, fast.taken())
            stacked = np.concatenate([stacked, *derived])
        before = fast.done
        out_times, out_values = fast.take_many(times, stacked)
        if stepper is not None:
            stepper.publish()  # (the rings may have grown)
        delivered = self._delivered
        skip = max(0, delivered - before)  # (the chunk engine returned those)
        if before == 0 and out_times.size:
            self._first = out_values[:1].copy()
        delivered = self._delivered = max(delivered, fast.done)
        verdicts = _verdicts(out_times[skip:], out_values[skip:])
        kept = self._kept
        if self._lazy:  # keep the samples from the first one not returned
            arrived = kept.base + kept.count  # (the chunk's first sample)
            kept.forget(delivered, self._sync_block)
            start = min(max(0, delivered - arrived), times.size)
            if start:  # (then every kept sample was returned: none is left)
                kept.skip(start)
                times, chunk = times[start:], {name: chunk[name][start:] for name in chunk}
            kept.extend(times, chunk)
        else:
            kept.extend(times, chunk)
            if kept.due:
                self._flush()
        if self._pending is self._empty:
            return verdicts
        return self._deliver(verdicts)

    def _ingest(self, times: FloatArray, signals: Mapping[str, ArrayLike]) -> Verdicts:
        """Validate, evaluate and commit one chunk (all or nothing); return its verdicts."""
        if times.ndim != 1:
            raise TraceError(f"times must be 1-D, got shape {times.shape}")
        if not self._built:
            self._build_chunk_engine()
        chunk = self._validate(times, signals)
        atom_values = self._evaluate_atoms(chunk, times, self._atoms, self._stream.n + self._offset)
        # ---- nothing above changed any state; commit the chunk
        stream = self._stream
        stream.times.append(times[None, :])
        stream.n += times.size
        if times.size:
            self._last_time = float(times[-1])
        for atom, values in zip(self._atoms, atom_values, strict=True):
            atom.stage(values)
        return self._step()

    def finish(self) -> Verdicts:
        """End the stream: every pending verdict is final, windows truncated at the end."""
        self._check_open()
        if self._lazy:  # the fast nodes end the stream themselves
            if self._stepper is not None:
                self._stepper.settle()
            self._stream.closed = True
            out = self._fast.finish()  # (a list, or the compiled engine's array)
            verdicts = self._fast_verdicts(out) if len(out) else self._empty
            self._leave_fast()  # (update() after the end: the chunk path's error)
            return self._deliver(verdicts)
        self._flush()
        self._leave_fast()
        self._stream.closed = True
        return self._deliver(self._step())

    # ------------------------------------------------------------------ queries

    def interval(self) -> RobustnessInterval:
        """RoSI bounds on the robustness at every pending sample and at the first sample.

        Each bound holds whatever samples arrive later (and wherever the stream ends); they
        tighten as samples arrive and meet at the final value.
        """
        self._flush()
        stream = self._stream
        memo: dict[int, Bounds] = {}
        lo, hi = self._root.pending_bounds(stream, memo)
        times = stream.time_span(self._root.done, stream.n).copy()
        if self._first is not None:
            start = (self._first, self._first)
        elif stream.n:
            start = (lo[:, 0], hi[:, 0])
        else:
            rows = stream.rows
            start = (np.full(rows, -math.inf), np.full(rows, math.inf))
        return RobustnessInterval(
            times, self._shaped(lo), self._shaped(hi), (self._row(start[0]), self._row(start[1]))
        )

    def status(self) -> str | NDArray[np.str_]:
        """The eager verdict at the first sample: ``"violated"``, ``"satisfied"`` or ``"open"``.

        ``"violated"`` once the robustness is certainly negative (its upper bound < 0),
        ``"satisfied"`` once certainly positive; a final robustness of exactly 0 stays
        ``"open"`` (the Boolean semantics decides there, see docs/semantics.md). An array of
        ``(B,)`` statuses for a batch.
        """
        lo, hi = self.interval().start
        violated, satisfied, undecided = STATUSES
        verdict = np.where(
            np.asarray(hi) < 0.0,
            violated,
            np.where(np.asarray(lo) > 0.0, satisfied, undecided),
        )
        return str(verdict) if self.batch is None else verdict

    @property
    def finished(self) -> bool:
        """Whether :meth:`finish` was called."""
        return self._stream.closed

    @property
    def last_time(self) -> float:
        """The time of the latest sample taken (``-inf`` before the first)."""
        if self._staged:
            return float(self._stage_times[self._staged - 1])
        return max(self._fast_time(), self._last_time)  # (the fast path's, or the chunk engine's)

    @property
    def samples(self) -> int:
        """How many samples have arrived."""
        if self._lazy:
            return self._kept.base + self._kept.count
        return self._offset + self._stream.n + self._staged + self._kept.count

    # ------------------------------------------------------------------ internals

    def _check_open(self) -> None:
        if self._stream.closed:
            raise TraceError(f"spec '{self.name}': the stream has finished; no more samples")

    def _validate(
        self, times: FloatArray, signals: Mapping[str, ArrayLike], previous: float | None = None
    ) -> dict[str, FloatArray]:
        where = f"spec '{self.name}'"
        last = self._last_time if previous is None else previous
        # the common case in two reductions; the located message only when one fails
        increasing = times.size < 2 or bool((times[1:] > times[:-1]).all())
        ordered = increasing and (times.size == 0 or float(times[0]) > last)
        # ordered: no NaN, and t_0 > last >= -inf, so every time is finite iff the last is
        if not (ordered and (times.size == 0 or math.isfinite(times[-1]))):
            self._raise_for_times(times, last, where)
        chunk: dict[str, FloatArray] = {}
        for name in self.signals:
            if name not in signals:
                hint = did_you_mean(name, [str(key) for key in signals])
                raise TraceError(f"{where}: the sample lacks signal '{name}'{hint}")
            values = _real_array(signals[name], where, "values", column=name)
            expected = (times.size,) if self.batch is None else (self.batch, times.size)
            if values.shape != expected and not (
                self.batch is not None and values.shape in ((times.size,), (1, times.size))
            ):
                raise TraceError(
                    f"{where}: signal has shape {values.shape}, expected {expected}", column=name
                )
            finite = np.isfinite(values)
            if not finite.all():
                index = np.unravel_index(int(np.argmin(finite)), values.shape)
                at = _number_text(times[index[-1]])
                raise TraceError(
                    f"{where}: value {_number_text(values[index])} at time {at} is not finite",
                    column=name,
                )
            chunk[name] = values
        return chunk

    @staticmethod
    def _raise_for_times(times: FloatArray, last: float, where: str) -> None:
        bad = np.flatnonzero(~np.isfinite(times))
        if bad.size:
            raise TraceError(f"{where}: sample time {_number_text(times[bad[0]])} is not finite")
        before = np.concatenate([[last], times[:-1]])
        i = int(np.flatnonzero(times <= before)[0])
        raise TraceError(
            f"{where}: sample at time {_number_text(times[i])} is not after the previous "
            f"sample (time {_number_text(before[i])}); timestamps must be strictly increasing"
        )

    def _evaluate_atoms(
        self, chunk: dict[str, FloatArray], times: FloatArray, atoms: list[Atom], base: int
    ) -> list[Any]:
        """The values of ``atoms`` on a chunk whose first sample is absolute sample ``base``.

        Raises:
            TraceError: Non-finite arithmetic, at the absolute sample number.
        """
        if not times.size:
            return [None] * len(atoms)
        try:
            # one errstate for the chunk: a plain predicate's difference may overflow to inf
            # without a warning, as offline (per atom it would cost more than the arithmetic)
            with np.errstate(over="ignore"):
                return [atom.evaluate(chunk, times) for atom in atoms]
        except TraceError as exc:  # sample numbers are chunk-relative: make them absolute
            message = re.sub(
                r"at sample (\d+)",
                lambda m: f"at sample {int(m.group(1)) + base}",
                exc.message,
            )
            raise TraceError(f"spec '{self.name}': {message}") from None

    def _step(self) -> Verdicts:
        stream = self._stream
        for node in self._nodes:
            node.advance(stream)
        root = self._root
        first, last = self._emitted, root.done
        offset = self._offset  # (the chunk engine started at this absolute sample)
        if first == 0 and last > 0 and not offset:
            self._first = root.values.view(0, 1)[:, 0].copy()
        first = min(max(first, self._delivered - offset), last)  # (the fast path returned those)
        values = root.values.view(first, last).copy()
        times = stream.time_span(first, last).copy()
        self._emitted = last
        self._delivered = max(self._delivered, last + offset)
        self._trim()
        return Verdicts(times, self._shaped(values))

    def _trim(self) -> None:
        """Drop the values and timestamps no node reads any more."""
        oldest = self._emitted
        for node, parents in self._readers:
            keep = self._emitted
            if parents:
                keep = parents[0].need_from
                for parent in parents[1:]:
                    keep = min(keep, parent.need_from)
            node.values.drop_before(keep)
            oldest = min(oldest, keep, node.need_from)  # (need_from <= done)
        self._stream.times.drop_before(oldest)

    def _shaped(self, values: FloatArray) -> FloatArray:
        if self.boolean:
            values = _coded(values)
        return values[0] if self.batch is None else values

    def _row(self, value: FloatArray) -> float | FloatArray:
        if self.boolean:
            value = _coded(value)
        return float(value[0]) if self.batch is None else value


def _coded(values: FloatArray) -> FloatArray:
    """Boolean values as +1 (holds) / -1 (fails), as docs/semantics.md codes them.

    The nodes compute the Boolean semantics with the robustness operators on atoms coded
    +1/-1, so an empty window (or ``true``/``false``) gives their identities, +-inf; the
    sign is the verdict (``satisfaction_signal`` is ``> 0``).
    """
    return np.where(np.asarray(values) > 0.0, 1.0, -1.0)


def _refused(plan: Plan, error: UnsupportedKind, name: str) -> SpecSemanticError:
    """A spec the chunk engine cannot run, located at the operator's first use."""
    spans = [n.formula.span for n in plan.nodes if n.kind == error.kind and n.formula.span]
    span = min(spans, key=lambda s: (s.line, s.column), default=None)
    return SpecSemanticError(
        f"spec '{name}' cannot be monitored online: {error}",
        path=f"spec '{name}'",
        line=span.line if span else None,
        column=span.column if span else None,
    )


def _count(what: str, value: Any, limit: int) -> int:
    """``block`` or ``batch`` as an int in ``[1, limit]``.

    Raises:
        ConfigError: Not an int (``bool`` included) or out of range, naming ``what``.
    """
    if isinstance(value, (np.generic, np.ndarray)):  # (not timedelta64, a numpy "integer")
        whole = value.ndim == 0 and value.dtype.kind in "iu"
    else:
        whole = isinstance(value, int) and not isinstance(value, bool)
    if not whole:
        raise ConfigError(f"{what} must be a positive int, got {_shown(value)}")
    count = int(value)
    if not 1 <= count <= limit:
        raise ConfigError(f"{what} must be between 1 and {limit:,}, got {_shown(count)}")
    return count


def _is_real_scalar(value: object) -> bool:
    """Whether ``value`` is a number a sample takes as a scalar.

    An ``int`` (not ``bool``), a ``float``, a numpy integer or floating scalar, or a 0-d
    array of one of those; not a string, bytes, complex, ``datetime64``, ``Decimal``, ...
    """
    if isinstance(value, float):
        return True
    if isinstance(value, int):
        return not isinstance(value, bool)
    # (dtype kinds, not isinstance: numpy's timedelta64 is a signedinteger subclass)
    return (
        isinstance(value, (np.generic, np.ndarray))
        and value.ndim == 0
        and value.dtype.kind in "iuf"
        and not isinstance(value, np.ma.MaskedArray)
    )


def _real(
    value: object, where: str, what: str, *, at: str = "", column: str | None = None
) -> float:
    """A sample's time or value (see :func:`_is_real_scalar`) as a float.

    Args:
        value: What the caller passed.
        where: The message's prefix (the spec).
        what: What ``value`` is, for the message (``"sample time"``, ``"value"``).
        at: Appended after the value in the message (``" at time 1.0"``).
        column: The signal, for the error.

    Raises:
        TraceError: Not such a number, or an int too large for a float.
    """
    if value.__class__ is float:
        return value
    if _is_real_scalar(value):
        try:
            return float(value)  # type: ignore[arg-type]
        except OverflowError:
            raise TraceError(
                f"{where}: {what} {_shown(value)}{at} is too large for a float", column=column
            ) from None
    hint = ""
    if isinstance(value, (list, tuple, np.ndarray)):
        hint = "; a sample of one stream is a scalar, of a batch a scalar or a (B,) array"
    raise TraceError(
        f"{where}: {what} {_shown(value)}{at} is not a number (an int or a float), "
        f"got {_type_name(value)}{hint}",
        column=column,
    )


def _real_array(value: object, where: str, what: str, *, column: str | None = None) -> FloatArray:
    """Numbers given as an array or (nested) sequences, as a float64 array.

    Numeric arrays (integer or floating dtypes) and sequences of ints and floats are taken;
    strings, bytes, bools, complex, ``datetime64``, masked arrays, ragged nestings and ints
    too large for a float are refused. A value beyond float64 (``longdouble``) becomes
    ``inf``, which the finiteness checks then name.

    Raises:
        TraceError: Naming ``what`` (``"times"``, ``"values"``) and the first bad element.
    """
    if value.__class__ is np.ndarray:
        array = value
        if array.dtype == np.float64:
            return array
    else:
        if isinstance(value, (str, bytes, bytearray, memoryview)):
            raise TraceError(
                f"{where}: {what} are {_shown(value)}, a {_type_name(value)}; expected ints "
                "or floats",
                column=column,
            )
        if isinstance(value, np.ma.MaskedArray):
            raise TraceError(
                f"{where}: {what} are a masked array; pass plain numbers (fill or drop the "
                "masked values)",
                column=column,
            )
        try:
            array = np.asarray(value)
        except (TypeError, ValueError, OverflowError):
            raise TraceError(
                f"{where}: {what} are not an array of numbers (the nesting is ragged)",
                column=column,
            ) from None
    kind = array.dtype.kind
    if kind in "iuf":
        if not isinstance(value, np.ndarray) and _holds_bool(value):
            raise TraceError(
                f"{where}: {what} hold a bool; expected ints or floats",
                column=column,
            )
        with np.errstate(over="ignore"):
            return array.astype(np.float64, copy=False)
    if kind == "O":  # Python objects: ints beyond int64, or things that are not numbers
        flat = array.ravel()
        out = np.empty(flat.size)
        for k, element in enumerate(flat):
            shown = _shown(element)
            shown = f"{what}: element {k}, {shown}," if flat.size > 1 else f"{what} {shown}"
            if not _is_real_scalar(element):
                raise TraceError(
                    f"{where}: {shown} not a number (an int or a float), got {_type_name(element)}",
                    column=column,
                )
            try:
                out[k] = float(element)
            except OverflowError:
                raise TraceError(
                    f"{where}: {shown} is too large for a float", column=column
                ) from None
        reshaped: FloatArray = out.reshape(array.shape)
        return reshaped
    noun = _DTYPE_NOUNS.get(kind, f"of dtype {array.dtype}")
    raise TraceError(f"{where}: {what} are {noun}; expected ints or floats", column=column)


#: What a refused array holds, by dtype kind, for messages.
_DTYPE_NOUNS = {
    "U": "strings",
    "S": "bytes",
    "b": "bools",
    "c": "complex numbers",
    "M": "datetime64 values",
    "m": "timedelta64 values",
}


def _holds_bool(value: object) -> bool:
    """Whether (nested) lists or tuples hold a bool or a bool array (numpy: 0 or 1)."""
    stack = [value]
    while stack:
        items = stack.pop()
        if not isinstance(items, (list, tuple)):
            continue
        for item in items:
            kind = item.__class__
            if kind is float or kind is int:
                continue
            if kind is bool or kind is np.bool_:
                return True
            if kind is list or kind is tuple:
                stack.append(item)
            elif isinstance(item, np.ndarray) and item.dtype.kind == "b":
                return True
    return False


def _number_text(value: float) -> str:
    """A time or value for a message: ``1.5``, ``inf``, never ``np.float64(1.5)``."""
    return repr(float(value))


def _type_name(value: object) -> str:
    """``str``, ``bool``, ``numpy.datetime64``: the type of a refused value, for messages."""
    kind = type(value)
    module = kind.__module__.split(".")[0]
    return kind.__name__ if module == "builtins" else f"{module}.{kind.__name__}"


def _shown(value: object) -> str:
    """A refused argument for a message: short, numbers plain (no numpy reprs)."""
    if isinstance(value, np.ndarray) and value.ndim:
        return f"(an array of shape {value.shape}, dtype {value.dtype})"
    if isinstance(value, (np.generic, np.ndarray)):  # a numpy scalar or 0-d array
        if value.dtype.kind in "biuf":
            value = value.item()
        else:
            return f"{value.dtype.name}({str(value)!r})"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**21:
        return f"(an int of {len(str(abs(value)))} digits)"
    return reprlib.repr(value)


def _fast_engine(plan: Plan, rows: int, until: str, batched: bool) -> Any:
    """The per-sample engine: compiled for one stream where it can be, else the Python nodes.

    (:mod:`mtlfalsify.online.compiled` loads numba: imported only for a one-stream monitor.)
    """
    if not batched:
        from mtlfalsify.online import compiled

        engine = compiled.build(plan, until)
        if engine is not None:
            return engine
    return fast_path.build(plan, rows, until, batched)


_new = object.__new__


def _verdicts(times: FloatArray, robustness: FloatArray) -> Verdicts:
    """``Verdicts(times, robustness)`` without the frozen dataclass's ``__setattr__`` calls.

    The per-sample path builds one per verdict.
    """
    verdicts = _new(Verdicts)
    _TIMES.__set__(verdicts, times)
    _ROBUSTNESS.__set__(verdicts, robustness)
    return verdicts


def _frozen(name: str) -> property:
    """The read-only property ``name`` of :class:`_Single`: its arrays, built when first read."""

    def read(self: _Single) -> FloatArray:
        step = self._step
        if step is not None:  # (the step's result: both arrays made from it, once)
            times, robustness = np.empty(1), np.empty(1)
            times[0], robustness[0] = step.real, step.imag
            _set_times(self, times)
            _set_robustness(self, robustness)
            self._step = None
        value: FloatArray = (_get_times if name == "times" else _get_robustness)(self)
        return value

    def assign(self: _Single, value: object) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")

    def delete(self: _Single) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")

    return property(read, assign, delete, "Shape ``(1,)``.")


class _Single(Verdicts):
    """One verdict whose ``times`` and ``robustness`` arrays are built when first read.

    The compiled per-sample path returns one of these per steady-state verdict, made by
    ``_Single()`` and one slot store: ``_step`` holds the compiled step's answer ``time +
    value * 1j`` until either array is read, when both become their ``(1,)`` arrays in the
    slots of :class:`Verdicts` (kept). The class call and the store run in C (``object``'s
    ``__init__`` and ``__setattr__``, not the frozen dataclass's Python ones: about 50 ns
    where the member descriptors' ``__set__`` calls took 140); the fields stay frozen (their
    properties refuse assignment and deletion with the dataclass's error). One small object
    per verdict and no ``__dict__``: a caller keeping every verdict pays the garbage
    collector little. A copy or pickle is a plain :class:`Verdicts`.
    """

    __slots__ = ("_step",)
    _step: complex | None

    __init__ = object.__init__  # (no fields: ``_step`` is set after)
    __setattr__ = object.__setattr__
    __delattr__ = object.__delattr__

    times = _frozen("times")  # (properties over the slots)
    robustness = _frozen("robustness")

    def __len__(self) -> int:
        return 1

    def __repr__(self) -> str:
        return f"Verdicts(times={self.times!r}, robustness={self.robustness!r})"

    def __reduce__(self) -> tuple[Callable[..., Verdicts], tuple[FloatArray, FloatArray]]:
        """Copied or pickled as the plain :class:`Verdicts` of its arrays."""
        return _verdicts, (self.times, self.robustness)


#: The slots of :class:`Verdicts` (set directly: it is frozen), their accessors bound once.
#: (Member descriptors: mypy types a slot read on the class as the instance's array, misc:
#: "conflicts with class variable access".)
_TIMES: Any
_ROBUSTNESS: Any
_TIMES, _ROBUSTNESS = Verdicts.times, Verdicts.robustness  # type: ignore[misc]
_get_times, _set_times = _TIMES.__get__, _TIMES.__set__
_get_robustness, _set_robustness = _ROBUSTNESS.__get__, _ROBUSTNESS.__set__

#: A signal not passed to the compiled engine's ``update`` (its keyword's default).
_MISSING = object()


def _compiled_update(monitor: OnlineMonitor, stepper: Stepper) -> Callable[..., Verdicts]:
    """:meth:`OnlineMonitor.update` for a monitor on the compiled engine, written for its signals.

    Straight-line code, one block per signal, with everything it reads bound in its
    closure. Each signal is a keyword-only parameter of its own name (a call passes it
    without building a ``**signals`` dict; other keywords are taken and ignored, as the
    method does); a float, an int or a numpy number (:data:`_NUMBERS`) goes into its slot
    as it is, the time into the clock slot, then one call of the compiled step
    (:mod:`mtlfalsify.online.stepper`) with one argument, and the verdict of the steady
    state is one :class:`_Single`. A signal whose name cannot be a parameter (a Python
    keyword, ``time``, a name of the function's own) is read from ``**signals``. Anything
    else takes the method's paths: :meth:`~OnlineMonitor._update_converted` (another type,
    a missing signal: the located error or the converted floats),
    :meth:`~OnlineMonitor._update_slow` (arithmetic offline rejects),
    :meth:`~OnlineMonitor._after_step` (several new values, or the step took nothing). The
    monitor binds the function as its ``update`` (an instance attribute, which shadows the
    method) while the compiled engine runs.

    For a formula without arithmetic atoms, where the C update can be built
    (:mod:`mtlfalsify.online.native_update`), the monitor's ``update`` is instead its
    ``Update`` object standing for this function: the same verdicts, the function itself
    taking every call but a plain one (float or ``np.float64`` time and signals).
    """
    names = tuple(name for _, name in stepper.named)
    numpy_first = stepper.numpy_first or (False,) * (1 + len(names))
    make = _update_factory(names, bool(stepper.derived), numpy_first)
    update = make(monitor, stepper, stepper.slots, stepper.clock, stepper.call, stepper.address)
    update.__doc__ = OnlineMonitor.update.__doc__
    made: Callable[..., Verdicts] = update
    if stepper.derived or "time" in names:  # (atoms computed in Python first; a signal
        return made  # named like the time parameter: the Python update's TypeError)
    from mtlfalsify.online.native_update import native_module

    native = native_module()
    if native is None:
        return made
    from mtlfalsify.online.stepper import STEADY, _native_step

    native_update: Callable[..., Verdicts] = native.Update(
        names=names,
        slots=stepper.engine.params.ctypes.data,
        scratch=stepper.scratch_address,
        step=_native_step.address,
        header=stepper.address,
        steady=STEADY,
        numpy_float=np.float64,
        monitor=monitor,
        single=_Single,
        before=update,
        after=monitor._after_step,
    )
    return native_update


#: The names :func:`_update_factory`'s functions use, which no signal parameter may shadow.
_OWN_NAMES = frozenset(
    [
        "monitor",
        "stepper",
        "slots",
        "clock",
        "call",
        "address",
        "empty",
        "last",
        "time",
        "signals",
        "mixed",
        "kind",
        "result",
        "code",
        "verdicts",
        "f64",
        "_NUMBERS",
        "_MISSING",
        "_Single",
        "_given",
        "_references",
    ]
)


def _given(named: dict[str, object], signals: dict[str, object]) -> dict[str, object]:
    """The signals a call of a compiled ``update`` passed, as the method's ``**signals``."""
    given = {name: value for name, value in named.items() if value is not _MISSING}
    given.update(signals)
    return given


@functools.cache
def _update_factory(
    names: tuple[str, ...], derived: bool, numpy_first: tuple[bool, ...]
) -> Callable[..., Callable[..., Verdicts]]:
    """The maker of :func:`_compiled_update`'s functions for signals ``names`` (compiled once).

    ``derived``: the formula has arithmetic atoms (their values go into their slots before
    the step, computed over floats: ``mixed`` says a value was an int or a numpy number).
    ``numpy_first``: for the time and each signal, whether the stream's first sample gave
    an ``np.float64``, whose class is then tested before ``float`` (the other order costs
    a stream of numpy scalars about 6 ns a value: a stream keeps the kind it starts with).
    """
    keywords = all(
        name.isascii()  # (Python normalises other identifiers: "ﬁ" would be "fi")
        and name.isidentifier()
        and not keyword.iskeyword(name)
        and name not in _OWN_NAMES
        for name in names
    )
    if keywords:  # (each value is its keyword parameter)
        values = list(names)
        header = ", ".join(f"{name}=_MISSING" for name in names)
        lines = [f"def update(time, *, {header}, **signals):"]
        named = ", ".join(f"{name!r}: {name}" for name in names)
        given = f"_given({{{named}}}, signals)"
    else:  # (read from the dict, into locals v0, v1, ...)
        values = [f"v{j}" for j in range(len(names))]
        lines = ["def update(time, **signals):"]
        lines += [
            f"    {value} = signals.get({name!r}, _MISSING)"
            for value, name in zip(values, names, strict=True)
        ]
        given = "signals"
    if derived:
        lines.append("    mixed = False")
    lines.append("    try:")
    kinds = [("f64", "float") if first else ("float", "f64") for first in numpy_first]
    for j, (value, (one, other)) in enumerate(zip(values, kinds[1:], strict=True)):
        lines += [  # (the class read once, the stream's first kind tested first)
            f"        kind = {value}.__class__",
            f"        if kind is not {one}:",
            f"            if kind is not {other} and kind not in _NUMBERS:",
            "                raise TypeError",
            *(["        if kind is not float:", "            mixed = True"] if derived else []),
            f"        slots[{j}] = {value}",
        ]
    one, other = kinds[0]
    lines += [
        "        kind = time.__class__",
        f"        if kind is not {one}:",
        f"            if kind is not {other} and kind not in _NUMBERS:",
        "                raise TypeError",
        "        clock[0] = time",
        "    except (TypeError, ValueError, OverflowError):",
        f"        return monitor._update_converted(time, {given})",
    ]
    if derived:
        pairs = ", ".join(f"{name!r}: {value}" for value, name in zip(values, names, strict=True))
        lines += [
            f"    if not monitor._derive(stepper, {{{pairs}}}, mixed):",
            f"        return monitor._update_slow(time, {given})",
        ]
    lines += [
        "    result = call(address)",
        "    if result == result:  # (the steady state: time + value * 1j)",
        "        if _references(last) == 2:  # (only this function holds it: reused)",
        "            last._step = result",
        "        else:",
        "            last = _Single()",
        "            last._step = result",
        "        verdicts = last",
        "    else:",
        "        code = result.imag",
        "        if code:  # (several new values, or the step took nothing)",
        f"            return monitor._after_step(int(code), time, {given})",
        "        verdicts = empty",
        "    if monitor._pending is not empty:",
        "        return monitor._deliver(verdicts)",
        "    return verdicts",
    ]
    source = "\n".join(
        [
            "def make(monitor, stepper, slots, clock, call, address):",
            "    empty = monitor._empty",
            "    last = _Single()  # (the latest steady-state verdict)",
            "    last._step = None",
            f"    {lines[0]}",
            "        nonlocal last",
            *(f"    {line}" for line in lines[1:]),
            "    return update",
        ]
    )
    namespace = {
        "f64": np.float64,  # (the common numpy scalar: tested before the set)
        "_NUMBERS": _NUMBERS,
        "_MISSING": _MISSING,
        "_Single": _Single,
        "_given": _given,
        "_references": sys.getrefcount,
    }
    exec(source, namespace)  # (our own code, over our own names and the spec's signal names)
    make: Callable[..., Callable[..., Verdicts]] = namespace["make"]
    return make


def _joined(first: Verdicts, second: Verdicts) -> Verdicts:
    """Verdicts of two consecutive evaluations, in order."""
    if not len(first):
        return second
    if not len(second):
        return first
    return Verdicts(
        np.concatenate([first.times, second.times]),
        np.concatenate([first.robustness, second.robustness], axis=-1),
    )
