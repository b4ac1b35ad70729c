"""The nodes of an online monitor: one per distinct sub-formula, each finalising its values.

A node holds the values it has *finalised* -- those no later sample can change -- for the
absolute sample indices ``[values.start, done)``, and drops the ones its parents no longer
read. On every step (:meth:`Node.advance`) it finalises what its children now allow, by
running the *offline* kernels (:func:`~mtlfalsify.semantics.windows.window_reduce`,
:func:`~mtlfalsify.semantics.until.until_signal`) on the buffered slice that covers the
windows of the new values. That is exact by construction:

* the window of sample i is selected by the same float comparisons of the same timestamps
  (``t_i + (a - 1e-9) <= t_j <= t_i + (b + 1e-9)``, past windows on the negated times), and
  a future value is finalised only once a sample strictly past its window has arrived (or the
  stream has ended, where windows truncate as offline), so the slice holds exactly the
  window's samples;
* the values are min/max of the same floats (until: clamp compositions, also min/max only),
  whose result does not depend on the order of evaluation.

Past operators with an unbounded window carry what has left the buffer: ``H``/``O`` a running
min/max; ``S`` the non-strict since value C of the dropped prefix, re-entered as one virtual
sample (its timestamp, ``phi = +inf``, ``psi = C``) at the front of the slice -- every pending
window contains it, and ``min(C, phi...)`` is exactly the contribution of the dropped
witnesses. So memory is O(window) for bounded operators and for unbounded past ones;
unbounded future operators (``G``, ``F``, ``U`` without a bound) keep their pending samples
until the stream ends, as their values are only known then.

:meth:`Node.pending_bounds` gives robust satisfaction intervals (RoSI) for the values not yet
final: every operator is monotone in its operands, so lower/upper bounds propagate through it;
a future window that may still gain samples bounds ``G``/``U`` from above by the known part
and is unbounded below (``F``: the converse).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.online.buffer import Columns
from mtlfalsify.online.sliding import SlidingReduce, SlidingUntil
from mtlfalsify.semantics import _common
from mtlfalsify.semantics.robustness import _iff, _implies  # the offline connectives
from mtlfalsify.semantics.until import until_signal
from mtlfalsify.semantics.windows import Windows, future_windows, window_reduce
from mtlfalsify.syntax import ast

FloatArray = NDArray[np.float64]
Bounds = tuple[FloatArray, FloatArray]

INF = math.inf


class Stream:
    """What every node reads: the timestamps that have arrived, and whether the stream ended.

    Attributes:
        rows: Streams in the batch (1 when unbatched).
        times: Timestamps of the absolute indices ``[times.start, n)`` still needed.
        n: Number of samples that have arrived.
        closed: Whether :meth:`OnlineMonitor.finish` was called (windows truncate at ``n``).
    """

    def __init__(self, rows: int) -> None:
        self.rows = rows
        self.times = Columns(1)
        self.n = 0
        self.closed = False

    def time_span(self, first: int, last: int) -> FloatArray:
        """Timestamps of absolute indices ``[first, last)``, 1-D."""
        return self.times.view(first, last)[0]


class Node:
    """One distinct sub-formula: finalised values ``[values.start, done)``.

    Attributes:
        children: The operand nodes.
        done: Number of finalised samples (absolute).
        values: The finalised values still read by a parent.
        need_from: The first absolute index of the children's values (and timestamps) that
            the next step reads.
    """

    def __init__(self, children: tuple[Node, ...], rows: int) -> None:
        self.children = children
        self.done = 0
        self.values = Columns(rows)
        self.need_from = 0

    def advance(self, stream: Stream) -> None:
        """Finalise every value the children's finalised values now determine."""
        raise NotImplementedError

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """RoSI ``(lo, hi)`` of the values ``[done, n)``, shape ``(rows, n - done)``."""
        raise NotImplementedError

    def _publish(self, values: FloatArray) -> None:
        self.values.append(values)
        self.done += values.shape[-1]


def bounds_from(node: Node, first: int, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
    """RoSI of ``node`` over ``[first, n)``: finalised values (``lo = hi``), then pending ones.

    ``memo`` (by node id) evaluates the pending bounds of a shared node once per call.
    """
    key = id(node)
    if key not in memo:
        memo[key] = node.pending_bounds(stream, memo)
    lo, hi = memo[key]
    if first >= node.done:
        return lo[:, first - node.done :], hi[:, first - node.done :]
    final = node.values.view(first, node.done)
    return np.concatenate([final, lo], axis=1), np.concatenate([final, hi], axis=1)


# --------------------------------------------------------------------------- atoms


class Atom(Node):
    """A predicate, set predicate or constant: its values are final on arrival.

    With ``truth`` its values are the Boolean semantics coded +1/-1 (as offline), so the
    same nodes above compute the Boolean verdict.

    The monitor evaluates a chunk with :meth:`evaluate` before it changes any state (that is
    where non-finite arithmetic raises), then hands the values over with :meth:`stage`.
    """

    def __init__(
        self,
        formula: ast.Predicate | ast.InSet | ast.Const,
        rows: int,
        scratch: frozenset,
        truth: bool = False,
    ) -> None:
        super().__init__((), rows)
        self.rows = rows
        self.truth = truth
        self.formula = formula
        self.scratch = scratch
        self._staged: FloatArray | None = None
        plain = isinstance(formula, ast.Predicate) and not truth and is_plain(formula)
        self._plain = plain_robustness(formula) if plain and ast.signals_of(formula) else None

    def evaluate(self, signals: dict[str, FloatArray], times: FloatArray) -> FloatArray:
        """Robustness of the atom on a chunk, shape ``(rows, k)``.

        Args:
            signals: The chunk's signals, ``(k,)`` (unbatched) or ``(rows, k)``.
            times: The chunk's timestamps ``(k,)`` (for error messages).

        Raises:
            TraceError: Non-finite arithmetic (the message gives the chunk-relative sample).
        """
        node = self.formula
        cache: dict = {}
        if self._plain is not None:
            # signal and number operands: the samples are validated finite already, and the
            # offline engine does not check a predicate's own difference either
            value = self._plain(signals)
        elif isinstance(node, ast.Const):
            value: FloatArray | float = INF if node.value else -INF
        elif isinstance(node, ast.Predicate):
            left = _common.evaluate_expr(node.left, signals, times, cache, self.scratch)
            right = _common.evaluate_expr(node.right, signals, times, cache, self.scratch)
            if self.truth:
                truth = _common.predicate_truth(node.op, left, right)
                return np.broadcast_to(np.asarray(truth, np.float64), (self.rows, times.size))
            out = _common.reusable_operand((node.left, node.right), [left, right], self.scratch)
            value = _common.predicate_robustness(node.op, left, right, out)
        else:
            coordinates = [
                _common.evaluate_expr(a, signals, times, cache, self.scratch) for a in node.args
            ]
            shape = np.broadcast_shapes(*(np.shape(c) for c in coordinates), times.shape)
            points = _common.stack_points(coordinates, shape)
            value = (_common.set_truth if self.truth else _common.set_robustness)(node, points)
        return _as_rows(value, (self.rows, times.size))

    def stage(self, values: FloatArray) -> None:
        """Hand over the values computed by :meth:`evaluate` for the next :meth:`advance`."""
        self._staged = values

    def advance(self, stream: Stream) -> None:
        """Publish the staged chunk."""
        if self._staged is not None:
            self._publish(self._staged)
            self._staged = None
        self.need_from = self.done

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """Atoms have no pending values."""
        empty = np.empty((stream.rows, 0))
        return empty, empty


def _streamed_until(
    phi: FloatArray, psi: FloatArray, windows: Windows, strict: bool
) -> FloatArray | None:
    """``until_signal`` for uniform windows ``[i, min(i + m, n - 1)]``, by the streaming kernel.

    A slice kernel call (a stream's end, RoSI, a non-uniform stretch) is one short slice,
    where :func:`until_signal`'s within-block loop over the window's offsets dominates; the
    streaming kernel on the slice followed by ``L - 1`` identity clamps ``(-inf, +inf)``
    (which leave every composition unchanged) gives each truncated window in a few
    vectorised passes. Same clamps, same min/max: the same floats. None where it does not
    apply (general or unbounded windows, ``k > 0``, ``m`` below the first witness).
    """
    if windows.offsets is None:
        return None
    k, m = windows.offsets
    first = 1 if strict else 0
    n = phi.shape[-1]
    if k != 0 or m is None or m < first or n <= first:
        return None
    rows, length = phi.shape[0], m - first + 1
    padded_p = np.full((rows, n - first + length - 1), -INF)
    padded_q = np.full((rows, n - first + length - 1), INF)
    padded_p[:, : n - first] = psi[:, first:]
    padded_q[:, : n - first] = phi[:, first:]
    ranged = SlidingUntil(rows, length).push([padded_p, padded_q])
    if not strict:
        return ranged
    out = np.empty(phi.shape)
    np.maximum(ranged, psi[:, : n - 1], out=out[:, : n - 1])  # the j = i term
    out[:, n - 1] = psi[:, n - 1]
    return out


def is_plain(node: ast.Predicate) -> bool:
    """Whether both operands of the predicate are signals or numbers (no arithmetic)."""
    return all(isinstance(e, (ast.Signal, ast.Num)) for e in (node.left, node.right))


def plain_robustness(node: ast.Predicate):
    """``signals -> robustness`` of ``left op right``: offline's ``predicate_robustness``.

    For a predicate over signals and numbers (:func:`is_plain`): the same function serves
    one sample (Python floats, the fast path) and a chunk (arrays, :class:`Atom`).

    ``<``, ``<=``: ``right - left``; ``>``, ``>=``: ``left - right`` (``left`` itself when
    ``right`` is the number 0, as offline); ``==``: ``-|left - right|``. The same IEEE
    operations on floats or on ``(B,)`` arrays (the numpy ufuncs) as the offline engine.
    """
    names = [e.name if isinstance(e, ast.Signal) else None for e in (node.left, node.right)]
    numbers = [
        None if n else float(e.value) for n, e in zip(names, (node.left, node.right), strict=True)
    ]
    op = node.op
    left_name, right_name = names
    left_number, right_number = numbers
    if left_name and right_name is None:  # x op c: the common case, one operation
        if op in ("<", "<="):
            return lambda sample: right_number - sample[left_name]
        if op in (">", ">="):
            if right_number == 0.0:
                return lambda sample: sample[left_name]
            return lambda sample: sample[left_name] - right_number
        return lambda sample: -abs(sample[left_name] - right_number)

    def value(sample, name, number):
        return sample[name] if name else number

    def compute(sample):
        left = value(sample, left_name, left_number)
        right = value(sample, right_name, right_number)
        if op in ("<", "<="):
            return right - left
        if op in (">", ">="):
            return left if right_name is None and right == 0.0 else left - right
        return -abs(left - right)

    return compute


def _as_rows(value: FloatArray | float, shape: tuple[int, int]) -> FloatArray:
    """An atom's values as ``(rows, k)``: a view where the shape allows, else broadcast."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        if value.shape == shape:
            return value
        if value.ndim == 1 and shape[0] == 1:
            return value.reshape(shape)
    return np.broadcast_to(np.asarray(value, np.float64), shape)


# --------------------------------------------------------------------------- connectives


_COMBINE = {"and": np.minimum, "or": np.maximum, "implies": _implies, "iff": _iff}


class Connective(Node):
    """``!``, ``&``, ``|``, ``->``, ``<->``: elementwise, final where the operands are.

    Args:
        kind: ``"not"``, ``"and"``, ``"or"``, ``"implies"`` or ``"iff"``.
    """

    def __init__(self, kind: str, children: tuple[Node, ...], rows: int) -> None:
        super().__init__(children, rows)
        self.kind = kind

    def _apply(self, operands: list[FloatArray]) -> FloatArray:
        if self.kind == "not":
            return np.negative(operands[0])
        return _COMBINE[self.kind](operands[0], operands[1])

    def advance(self, stream: Stream) -> None:
        """Combine the operands' newly finalised values."""
        children = self.children
        new_done = children[0].done if len(children) == 1 else min(c.done for c in children)
        if new_done > self.done:
            operands = [child.values.view(self.done, new_done) for child in self.children]
            self._publish(self._apply(operands))
        self.need_from = self.done

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """Interval arithmetic: negation swaps the bounds; min/max/implication are monotone."""
        spans = [bounds_from(child, self.done, stream, memo) for child in self.children]
        if self.kind == "not":
            lo, hi = spans[0]
            return np.negative(hi), np.negative(lo)
        (l_lo, l_hi), (r_lo, r_hi) = spans
        if self.kind in ("and", "or"):
            op = _COMBINE[self.kind]
            return op(l_lo, r_lo), op(l_hi, r_hi)
        if self.kind == "implies":
            return _implies(l_hi, r_lo), _implies(l_lo, r_hi)
        lo = np.minimum(_implies(l_hi, r_lo), _implies(r_hi, l_lo))
        hi = np.minimum(_implies(l_lo, r_hi), _implies(r_lo, l_hi))
        return lo, hi


# --------------------------------------------------------------------------- temporal


class Temporal(Node):
    """A temporal operator over ``[a, b]``: G/F/U (future) or H/O/S (past).

    Args:
        op: ``"min"`` (G, H), ``"max"`` (F, O) or ``"until"`` (U, S).
        past: Whether it looks backwards (H, O, S).
        interval: The resolved interval.
        children: ``(child,)``, or ``(phi, psi)`` for until/since.
        strict: Until/since: the strict variant, else non-strict (the plan's
            :attr:`~mtlfalsify.semantics.plan.PlanNode.until`: it has rewritten inclusive).
    """

    def __init__(
        self,
        op: str,
        past: bool,
        interval: ast.Interval,
        children: tuple[Node, ...],
        rows: int,
        strict: bool,
    ) -> None:
        super().__init__(children, rows)
        self.op = op
        self.past = past
        self.strict = strict
        self.c_lo, self.c_hi = _common.window_constants(interval)
        self.bounded = not math.isinf(self.c_hi)
        # unbounded past: what has left the buffer (H/O: running min/max; S: since value)
        self.carry = np.full((rows, 1), INF if op == "min" else -INF)
        # S: timestamp of the last dropped sample (set by _fold before anything reads it: any
        # time a stream can hold, negative ones included)
        self.carry_time = -INF
        # bounded future: the streaming kernel (mtlfalsify.online.sliding), set up lazily
        self._fast: SlidingReduce | SlidingUntil | None = None
        self._fast_disabled = self.past or not self.bounded
        self._fast_offsets = (0, 0)
        self._fast_shift = 0
        self._fast_fed = 0
        self._fast_out = Columns(rows)

    # -------------------------------------------------------------- shared kernels

    def _reduce(self, operands: list[FloatArray], times: FloatArray) -> FloatArray:
        """The offline kernel on a slice: values at every sample of ``times``."""
        if self.past:
            reversed_times = np.negative(times[::-1])
            windows = future_windows(reversed_times, self.c_lo, self.c_hi)
            flipped = [v[:, ::-1] for v in operands]
            return self._kernel(flipped, windows)[:, ::-1]
        return self._kernel(operands, future_windows(times, self.c_lo, self.c_hi))

    def _kernel(self, operands: list[FloatArray], windows: Windows) -> FloatArray:
        if self.op == "until":
            streamed = _streamed_until(operands[0], operands[1], windows, self.strict)
            if streamed is not None:
                return streamed
            return until_signal(operands[0], operands[1], windows, self.strict)
        return window_reduce(operands[0], windows, np.minimum if self.op == "min" else np.maximum)

    def _children_done(self) -> int:
        children = self.children
        done = children[0].done
        return done if len(children) == 1 else min(done, children[1].done)

    # -------------------------------------------------------------- future operators

    def _future_final(self, stream: Stream) -> tuple[int, FloatArray | None]:
        """How many pending values are final, and the exact window bounds ``(lo, hi)`` of each.

        The bounds are None when verified to be ``[i + k, i + m]`` (the streaming kernel's
        offsets). Only samples whose window can have closed are examined (those at least
        ``b`` before the latest sample, found with a margin, then decided exactly).
        """
        pending = min(stream.n, self._children_done()) - self.done
        if pending <= 0 or not (self.bounded or stream.closed):
            return 0, np.empty((2, 0), dtype=np.intp)
        times = stream.time_span(self.done, stream.n)
        if not stream.closed:
            latest = float(times[-1])
            margin = 1e-6 * (abs(latest) + abs(self.c_hi) + 1.0)
            pending = min(
                pending, int(np.searchsorted(times, latest - self.c_hi + margin, "right"))
            )
        if self._fast is not None and self.bounded and not stream.closed:
            uniform = self._uniform_final(stream, times, pending)
            if uniform is not None:
                return uniform
        candidates = times[:pending]
        if self.bounded:
            hi = self.done + np.searchsorted(times, candidates + self.c_hi, side="right") - 1
        else:
            hi = np.full(pending, stream.n - 1)
        final = hi < self._children_done()  # every sample of the window is final ...
        if not stream.closed:
            final &= hi + 1 < stream.n  # ... and a sample past the window has arrived
        count = int(np.count_nonzero(final))  # a prefix: hi is non-decreasing
        index = self.done + np.arange(count)
        lo = np.maximum(
            self.done + np.searchsorted(times, candidates[:count] + self.c_lo, "left"), index
        )
        return count, np.stack([lo, hi[:count]])

    def _uniform_final(
        self, stream: Stream, times: FloatArray, pending: int
    ) -> tuple[int, None] | None:
        """:meth:`_future_final` in O(count) when the windows have the streaming offsets.

        The guess ``[i + k, i + m]`` is verified with the exact comparisons of the window
        rule (as :mod:`mtlfalsify.semantics.windows` verifies uniform traces); the first
        sample after the verified ones must not be final. None if either check fails.
        """
        k, m = self._fast_offsets
        count = min(pending, stream.n - 1 - m - self.done, self._children_done() - m - self.done)
        count = max(count, 0)
        check_lo = k or self.c_lo > 0.0  # (k = 0, a = 0: t_i >= t_i + c_lo always holds)
        if count == 1:  # the per-sample case: the same comparisons on Python floats
            at = float(times[0])
            upper, lower = at + self.c_hi, at + self.c_lo
            ok = float(times[m]) <= upper < float(times[m + 1])
            ok = ok and (not check_lo or float(times[k]) >= lower)
            if not (ok and (not k or float(times[k - 1]) < lower)):
                return None
        elif count:
            from mtlfalsify.online.kernels import uniform_windows  # (numba: on first use)

            if not uniform_windows(times, count, k, m, self.c_lo, self.c_hi, bool(check_lo)):
                return None
        if count < pending:  # the next sample must not be final yet
            bound = float(times[count]) + self.c_hi
            if not float(times[-1]) <= bound:  # (else its window is still open)
                after = int(np.searchsorted(times, bound, side="right"))
                if self.done + after - 1 < self._children_done() and self.done + after < stream.n:
                    return None
        return count, None  # every window is [i + k, i + m]

    def _future_advance(self, stream: Stream) -> None:
        count, bounds = self._future_final(stream)
        fast = self._fast_values(stream, count, bounds)
        if count and fast is None:
            if bounds is None:  # verified uniform windows
                end = self.done + count + self._fast_offsets[1]
            else:
                end = int(bounds[1, -1]) + 1
            operands = [child.values.view(self.done, end) for child in self.children]
            out = self._reduce(operands, stream.time_span(self.done, end))
            fast = np.ascontiguousarray(out[:, :count])
        if count:
            self._publish(fast)
        self.need_from = self.done
        if self._fast is not None:
            self._fast_out.drop_before(self.done + self._fast_shift)

    def _fast_values(
        self, stream: Stream, count: int, bounds: FloatArray | None
    ) -> FloatArray | None:
        """The streaming kernel's values for the ``count`` finalised samples, if it applies.

        It is set up on the first final window ``[i + k, i + m]`` and applies to every sample
        whose exact window has the same offsets (uniform sampling); others (non-uniform
        timestamps, windows truncated at the end) take the slice kernel.
        """
        if self._fast is None and count and not self._fast_disabled:
            self._start_fast(stream, int(bounds[0, 0]) - self.done, int(bounds[1, 0]) - self.done)
        if self._fast is None:
            return None
        fed = self._fast_fed
        children_done = self._children_done()
        if children_done > fed:
            operands = [child.values.view(fed, children_done) for child in self.children]
            if self.op == "until":
                operands = operands[::-1]  # (the streaming kernel takes [psi, phi])
            self._fast_out.append(self._fast.push(operands))
            self._fast_fed = children_done
        if not count:
            return None
        k, m = self._fast_offsets
        uniform = bounds is None  # else check each exact window against the offsets
        if not uniform:
            index = self.done + np.arange(count)
            uniform = bool(((bounds[0] == index + k) & (bounds[1] == index + m)).all())
        first = self.done + self._fast_shift
        if not uniform or self._fast_out.stop < first + count:
            return None
        out = self._fast_out.view(first, first + count)
        if self.op == "until" and self.strict and k == 0:  # the j = i term
            out = np.maximum(out, self.children[1].values.view(self.done, self.done + count))
        return out  # (a view of the kernel's output: published, i.e. copied, at once)

    def _start_fast(self, stream: Stream, k: int, m: int) -> None:
        rows = stream.rows
        if self.op == "until":
            # RU over [i + first, i + m]; the min of phi before the window is not streamed
            first = max(k, 1) if self.strict else k
            lead = 1 if self.strict else 0
            if first > lead or m < first:
                self._fast_disabled = True
                return
            self._fast = SlidingUntil(rows, m - first + 1)
        else:
            if m < k:
                self._fast_disabled = True
                return
            first = k
            self._fast = SlidingReduce(
                rows, m - k + 1, np.minimum if self.op == "min" else np.maximum
            )
        self._fast_offsets = (k, m)
        self._fast_shift = first  # the window of sample i starts at i + first
        self._fast_fed = self.done + first
        self._fast_out = Columns(rows)
        self._fast_out.start = self._fast_out.stop = self._fast_fed  # window start indices

    # -------------------------------------------------------------- past operators

    def _past_start(self, stream: Stream, last: int) -> int:
        """First absolute index in the past window of sample ``last`` (the slice start)."""
        if not self.bounded:
            return self.need_from
        first = self.need_from
        times = stream.time_span(first, last + 1)
        bound = -float(times[-1]) + self.c_hi
        return first + int(np.count_nonzero(np.negative(times) > bound))

    def _window_end(self, times: FloatArray) -> int:
        """Index in ``times`` of the last sample in the past window of the last sample, or -1."""
        bound = -float(times[-1]) + self.c_lo
        return int(np.count_nonzero(np.negative(times) >= bound)) - 1

    def _with_carry(self, operands: list[FloatArray], times: FloatArray):
        """Since over an unbounded window: prepend the virtual sample of the dropped prefix.

        Only an unbounded since has one (:meth:`_fold`); a bounded one's slice starts at its
        oldest window, and a virtual sample there would break the time order of the slice.
        """
        if self.op != "until" or self.bounded or self.need_from == 0:
            return operands, times
        rows = operands[0].shape[0]
        phi = np.concatenate([np.full((rows, 1), INF), operands[0]], axis=1)
        psi = np.concatenate([self.carry, operands[1]], axis=1)
        return [phi, psi], np.concatenate([[self.carry_time], times])

    def _fold(self, operands: list[FloatArray], times: FloatArray, count: int) -> None:
        """Drop the first ``count`` samples of the slice into the carry (unbounded past)."""
        if count <= 0:
            return
        if self.op != "until":
            reduce = np.minimum if self.op == "min" else np.maximum
            folded = reduce.reduce(operands[0][:, :count], axis=1, keepdims=True)
            self.carry = reduce(self.carry, folded)
        else:
            phi, psi = operands[0][:, :count], operands[1][:, :count]
            if self.need_from > 0:
                phi = np.concatenate([np.full((phi.shape[0], 1), INF), phi], axis=1)
                psi = np.concatenate([self.carry, psi], axis=1)
            # C = max_j min(psi_j, min_{j < k <= last} phi_k): non-strict since at the last
            # dropped sample, over everything before it (unbounded until on the reversed slice)
            n = phi.shape[1]
            flipped = until_signal(phi[:, ::-1], psi[:, ::-1], Windows(n, (0, None)), False)
            self.carry = flipped[:, :1].copy()
            self.carry_time = float(times[count - 1])
        self.need_from += count

    # -------------------------------------------------------------- advance / bounds

    def advance(self, stream: Stream) -> None:
        """Finalise what the children and the arrived timestamps determine (module docstring)."""
        if not self.past:
            self._future_advance(stream)
            return
        new_done = self._children_done()
        if new_done <= self.done:
            return
        start = self._past_start(stream, self.done)
        operands = [child.values.view(start, new_done) for child in self.children]
        times = stream.time_span(start, new_done)
        carried, carried_times = self._with_carry(operands, times)
        out = self._reduce(carried, carried_times)[:, -(new_done - self.done) :]
        if not self.bounded and self.op != "until":
            out = (np.minimum if self.op == "min" else np.maximum)(self.carry, out)
        self._publish(np.ascontiguousarray(out))
        if self.bounded:
            self.need_from = self._past_start(stream, new_done - 1)
        else:
            self._fold(operands, times, self._window_end(times) + 1 - (self.need_from - start))

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """RoSI of the pending values (see the module docstring)."""
        if self.done >= stream.n:
            empty = np.empty((stream.rows, 0))
            return empty, empty
        start = self.done if not self.past else self._past_start(stream, self.done)
        spans = [bounds_from(child, start, stream, memo) for child in self.children]
        times = stream.time_span(start, stream.n)
        results = []
        for side in (0, 1):
            operands = [span[side] for span in spans]
            if self.past:
                operands, carried_times = self._with_carry(operands, times)
                out = self._reduce(operands, carried_times)[:, -(stream.n - self.done) :]
                if not self.bounded and self.op != "until":
                    out = (np.minimum if self.op == "min" else np.maximum)(self.carry, out)
            else:
                out = self._reduce(operands, times)
            results.append(out)
        lo, hi = results
        if not self.past and not stream.closed:
            if self.bounded:
                ends = np.searchsorted(times, times + self.c_hi, side="right")
                open_window = ends >= times.size  # no sample past the window yet
            else:
                open_window = np.ones(times.size, dtype=bool)
            if self.op == "max":
                hi = np.where(open_window, INF, hi)
            else:  # G and U: more samples can only lower G and raise U
                if self.op == "min":
                    lo = np.where(open_window, -INF, lo)
                else:
                    hi = np.where(open_window, INF, hi)
        return lo, hi


# --------------------------------------------------------------------------- prev


class Previous(Node):
    """``prev(phi)``: the operand's value one sample back, ``+inf`` at the first sample.

    The value at sample i is final once sample i has arrived and the operand's value at
    i - 1 is final; it reads only that one value back (``need_from = done - 1``).
    """

    def advance(self, stream: Stream) -> None:
        """Publish the operand's newly final values, one sample later."""
        (child,) = self.children
        new_done = min(child.done + 1, stream.n)
        if new_done > self.done:
            first = self.done
            if first == 0:
                moved = child.values.view(0, new_done - 1)
                head = np.full((moved.shape[0], 1), INF)
                self._publish(np.concatenate([head, moved], axis=1))
            else:  # (append copies the view into this node's ring)
                self._publish(child.values.view(first - 1, new_done - 1))
        self.need_from = max(self.done - 1, 0)

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """The operand's bounds one sample back (``+inf`` at the first sample)."""
        (child,) = self.children
        width = stream.n - self.done
        if self.done == 0:
            lo, hi = bounds_from(child, 0, stream, memo)
            head = np.full((stream.rows, 1), INF)
            return (
                np.concatenate([head, lo[:, : width - 1]], axis=1)[:, :width],
                np.concatenate([head, hi[:, : width - 1]], axis=1)[:, :width],
            )
        lo, hi = bounds_from(child, self.done - 1, stream, memo)
        return lo[:, :width], hi[:, :width]


# --------------------------------------------------------------------------- next


class Next(Node):
    """``next(phi)``: the operand's value one sample ahead, ``+inf`` at the last sample.

    The value at sample i is final once the operand's value at i + 1 is final (so sample
    i + 1 has arrived), or, at the last sample, once the stream has ended (rtamt's weak
    ``next``, as offline: :func:`mtlfalsify.semantics.robustness.shifted`).
    """

    def advance(self, stream: Stream) -> None:
        """Publish the operand's final values from the second on, one sample earlier."""
        (child,) = self.children
        ahead = child.done - 1  # the samples whose next sample's value is final
        new_done = stream.n if stream.closed and child.done == stream.n else ahead
        if new_done > self.done:
            parts = []
            if ahead > self.done:
                parts.append(child.values.view(self.done + 1, ahead + 1))
            if new_done > max(ahead, self.done):  # the last sample of an ended stream
                parts.append(np.full((stream.rows, 1), INF))
            self._publish(parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1))
        self.need_from = self.done

    def pending_bounds(self, stream: Stream, memo: dict[int, Bounds]) -> Bounds:
        """The operand's bounds one sample ahead; the last sample's is unbounded.

        Before the stream ends, the sample after the latest may arrive (any value) or not
        (``+inf``): ``(-inf, +inf)``.
        """
        (child,) = self.children
        width = stream.n - self.done
        if width <= 0:
            empty = np.empty((stream.rows, 0))
            return empty, empty
        lo, hi = bounds_from(child, self.done + 1, stream, memo)
        tail = np.full((stream.rows, 1), INF if stream.closed else -INF)
        top = np.full((stream.rows, 1), INF)
        return np.concatenate([lo, tail], axis=1), np.concatenate([hi, top], axis=1)
