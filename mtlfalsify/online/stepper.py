"""One sample into the compiled engine for a fraction of a microsecond: a call with no arrays.

A numba call costs little once inside; getting there is the cost. The dispatcher of
:func:`mtlfalsify.online.compiled_kernels.step_kernel` types its four array arguments on
every call and unboxes each (about 0.5 us a sample, most of a sample's cost); the engine's
arrays do not change between calls, only when a ring or the kept table grows. So
:class:`Stepper` writes their addresses and shapes once into an int64 *header* and calls
:func:`_step` -- the compiled entry point of its one signature, not the dispatcher -- with
one scalar, the header's address. :func:`_step` rebuilds the arrays from the header
(:func:`numba.carray`, no copies), checks the sample, runs the engine's
:func:`~mtlfalsify.online.compiled_kernels._advance` (the same node rules and floats as
every other path), keeps the sample for the chunk engine (:mod:`mtlfalsify.online.kept`)
and answers with one complex number (see :func:`_step`).

The sample's time and signal values are written before the call into the scratch slot
(:attr:`Stepper.clock`) and the engine's slots (a memoryview of ``params[0]``,
:attr:`Stepper.slots`): a float, an int or a numpy integer or floating scalar becomes the
same float64 as ``np.asarray(value, np.float64)`` gives (the chunk path's conversion), at
the cost of a list store, the same for an ``np.float64`` as for a float (an argument of the
entry point would cost a float less and an ``np.float64`` more: numba converts it to a new
float first).

Safety: the arrays whose addresses the header holds are referenced by the engine and the
kept table; every place that replaces one (:meth:`Stepper.grow`, after a chunk,
:meth:`~mtlfalsify.online.kept.KeptSamples.reserve`) rewrites the header before the next call.
"""

from __future__ import annotations

import math
import operator

import numpy as np
from numba import carray, cfunc, njit, types
from numba.extending import intrinsic
from numpy.typing import NDArray

from mtlfalsify.online import compiled_kernels
from mtlfalsify.online.compiled import DONE, MASK, ROOT, ROW, CompiledEngine, N
from mtlfalsify.online.kept import COUNT, LIMIT, KeptSamples

# header slots: (address, shape...) of each array
RINGS, WEDGES, STATE, PARAMS, KEPT = 0, 3, 6, 9, 12
META, SCRATCH, DELIVERED, NAMED, SLOTS = 15, 16, 17, 18, 19
HEADER = 20
#: The code in a :func:`_step` answer that is not the steady state's: it took the sample and
#: no root value became final (a positive code: that many did); or it took nothing: a ring
#: must grow, the sample is invalid, the kept table is at its limit.
NOTHING, GROW, INVALID, KEPT_FULL = 0, -1, -2, -3


@intrinsic
def _float_pointer(typingctx, address):  # pragma: no cover - compiled
    """A ``float64*`` from an int64 address."""
    signature = types.CPointer(types.float64)(types.int64)

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(sig.return_type))

    return signature, codegen


@intrinsic
def _int_pointer(typingctx, address):  # pragma: no cover - compiled
    """An ``int64*`` from an int64 address."""
    signature = types.CPointer(types.int64)(types.int64)

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], context.get_value_type(sig.return_type))

    return signature, codegen


#: The code of :func:`_take`'s steady state (one root value became final, the first the
#: monitor has not returned and not the first of the stream): no count of new values is
#: that large.
STEADY = 1 << 62


@njit(inline="always")
def _take(address):  # pragma: no cover - compiled
    """Take the sample whose time is in the scratch slot and values in ``params[0]``; keep it.

    Returns ``(code, time, value)``: :data:`STEADY` with the root value's time and value
    (the header's ``DELIVERED`` then counts it); otherwise :data:`NOTHING` (it took the
    sample, no new root value), a positive count (it took the sample; that many new root
    values, to be read from the rings), or, taking nothing, :data:`INVALID` (a time not
    finite or not after the last one, a value not finite: the monitor's validation names
    it), :data:`GROW` (a ring must grow first) or :data:`KEPT_FULL` (the kept table is at
    its limit or full).
    """
    header = carray(_int_pointer(address), HEADER)
    rings = carray(_float_pointer(header[RINGS]), (header[RINGS + 1], header[RINGS + 2]))
    wedges = carray(_int_pointer(header[WEDGES]), (header[WEDGES + 1], header[WEDGES + 2]))
    state = carray(_int_pointer(header[STATE]), (header[STATE + 1], header[STATE + 2]))
    params = carray(_float_pointer(header[PARAMS]), (header[PARAMS + 1], header[PARAMS + 2]))
    kept = carray(_float_pointer(header[KEPT]), (header[KEPT + 1], header[KEPT + 2]))
    meta = carray(_int_pointer(header[META]), 2)
    times = carray(_float_pointer(header[SCRATCH]), 1)
    time = times[0]
    n = state[0, N]
    if time - time != 0.0 or (n and not time > rings[0, (n - 1) & state[0, MASK]]):
        return INVALID, 0.0, 0.0
    for j in range(header[SLOTS]):
        value = params[0, j]
        if value - value != 0.0:  # NaN or an infinity
            return INVALID, 0.0, 0.0
    count = meta[COUNT]
    if count >= meta[LIMIT] or count >= kept.shape[0]:
        return KEPT_FULL, 0.0, 0.0
    new = compiled_kernels._advance(rings, wedges, state, params, times, params[:1].T)
    if new < 0:
        return GROW, 0.0, 0.0
    kept[count, 0] = time
    for j in range(header[NAMED]):
        kept[count, 1 + j] = params[0, j]
    meta[COUNT] = count + 1
    if new == 1:
        root = state[0, ROOT]
        first = state[root, DONE] - 1
        delivered = carray(_int_pointer(header[DELIVERED]), 1)
        if first >= delivered[0] and first:
            delivered[0] = first + 1
            at = first & state[0, MASK]
            return STEADY, rings[0, at], rings[state[root, ROW], at]
    return new, 0.0, 0.0


@njit("complex128(int64)", cache=True)
def _step(address):  # pragma: no cover - compiled
    """:func:`_take`, answered with one complex number (the Python update's call).

    One boxed object (a 4-tuple of code, count, time and value cost about 30 ns more a
    call): in the steady state ``time + value * 1j``, otherwise ``nan + code * 1j`` (the
    real part NaN, which no sample time is).
    """
    code, time, value = _take(address)
    if code == STEADY:
        return complex(time, value)
    return complex(math.nan, code)


@cfunc(types.int64(types.int64), cache=True)
def _native_step(address):  # pragma: no cover - compiled
    """:func:`_take` for :mod:`mtlfalsify.online.native_update`'s C call: returns the code.

    In the steady state the root value's time and value go into the scratch slots 1 and 2.
    """
    code, time, value = _take(address)
    if code == STEADY:
        header = carray(_int_pointer(address), HEADER)
        scratch = carray(_float_pointer(header[SCRATCH]), 3)
        scratch[1] = time
        scratch[2] = value
    return code


class Stepper:
    """The address-based call of one compiled engine, and the header it reads.

    Args:
        engine: The compiled engine.
        kept: Its monitor's kept samples (one stream, the engine's signals in order).
        delivered: The monitor's count of root values returned, ``(1,)`` int64.

    Attributes:
        call: The compiled ``(address) -> complex`` (:func:`_step`).
        address: The header's address.
        slots: A memoryview of the engine's slots (signals, then derived values).
        clock: A memoryview of the sample's time slot (the header's ``SCRATCH``).
        named: ``(slot, signal)`` of each signal.
        derived: ``(slot, compiled function)`` of each arithmetic atom.
    """

    NOTHING, GROW, INVALID, KEPT_FULL = NOTHING, GROW, INVALID, KEPT_FULL

    def __init__(
        self, engine: CompiledEngine, kept: KeptSamples, delivered: NDArray[np.int64]
    ) -> None:
        self.engine = engine
        self.kept = kept
        self.header = np.zeros(HEADER, np.int64)
        self._scratch = np.zeros(3)  # (the time; the C call's verdict)
        self.header[META] = kept.meta.ctypes.data
        self.header[SCRATCH] = self._scratch.ctypes.data
        self.header[DELIVERED] = delivered.ctypes.data
        self._delivered = delivered  # (alive while the header points at it)
        self.header[NAMED] = len(engine.signals)
        self.header[SLOTS] = len(engine.signals) + len(engine.derived)
        kept.header, kept.slot = self.header, KEPT
        kept.publish()
        self._published: tuple = (None,) * 4
        self.publish()
        self.address = self.header.ctypes.data
        self.scratch_address = self._scratch.ctypes.data
        self.slots = memoryview(engine.params[0])
        self.clock = memoryview(self._scratch)
        self.named = engine.named_slots
        self.derived = engine.derived
        self.call = _entry_point(_step)
        #: Per value (the time, then each signal), whether the stream's first sample gave an
        #: ``np.float64`` (set by the monitor at that sample; None before).
        self.numpy_first: tuple[bool, ...] | None = None

    def publish(self) -> None:
        """Write the engine's arrays' addresses and shapes into the header where they moved.

        (``state`` and ``params`` stay; the rings and wedges move when they grow. Reading an
        array's address costs about a microsecond, so unmoved arrays are skipped.)
        """
        engine, header = self.engine, self.header
        arrays = (engine.rings, engine.wedges, engine.state, engine.params)
        if all(map(operator.is_, arrays, self._published)):
            return
        for slot, array in zip((RINGS, WEDGES, STATE, PARAMS), arrays, strict=True):
            header[slot : slot + 3] = (array.ctypes.data, *array.shape)
        self._published = arrays

    def grow(self) -> None:
        """Grow the engine's rings after :data:`GROW` (then call again)."""
        self.engine._grow()
        self.publish()

    def settle(self) -> None:
        """Bring the engine's root count up to date (the compiled step does not write it)."""
        engine = self.engine
        engine.done = int(engine.state[engine.state[0, ROOT], DONE])


def last_time(engine: CompiledEngine) -> float:
    """The time of the compiled engine's latest sample (``-inf`` before the first)."""
    n = engine.taken()
    return float(engine.rings[0, (n - 1) & engine._mask()]) if n else -math.inf


def _entry_point(dispatcher):
    """The compiled function of a one-signature numba dispatcher, without the dispatch.

    (Calling it skips the argument typing; the arguments must be of that signature.)
    """
    (compiled,) = dispatcher.overloads.values()
    return compiled.entry_point
