"""The per-sample fast path of :meth:`OnlineMonitor.update`: no chunk machinery per sample.

One node object per sub-formula, evaluated on the current sample only. Values are Python
floats for one stream, ``(B,)`` arrays for B streams in lockstep (the same node code: only
the min/max functions differ), so a sample costs a few attribute reads and float operations
per node instead of a few numpy calls per node.

Windows are decided by exactly the float comparisons of the offline window rule
(:func:`~mtlfalsify.semantics._common.window_constants`, :mod:`mtlfalsify.semantics.windows`):
sample j is in the future window of i iff ``j >= i`` and ``t_i + c_lo <= t_j <= t_i + c_hi``,
in the past window iff ``j <= i`` and ``-t_i + c_lo <= -t_j <= -t_i + c_hi``; a future value
is final once a sample later than ``t_i + c_hi`` has arrived and the children's values over
the window are final (the rule of :mod:`mtlfalsify.online.nodes`). Both window ends move
forward with i, so each window aggregate comes from a two-stack queue (:class:`_Queue`, the
one implementation for every operator) of an associative operation in O(1) amortised work
per sample: min or max (``G``, ``F``,
``H``, ``O``), or the clamp composition of :mod:`mtlfalsify.semantics.until` for ``U``.
These use only min and max of the operands, so every value is the same float the offline
engine selects (min/max do not depend on the grouping). Arithmetic is the offline engine's:
plain predicates (signal or number operands) are the same IEEE subtraction, written as a
Python operation; any other atom calls the numpy atom of :mod:`mtlfalsify.online.nodes` on
the one sample.

The fragment: every atom, the connectives, bounded future ``G``/``F`` (any interval),
bounded future ``U`` over ``[0, b]``, ``H``/``O`` (bounded or not), ``prev`` (so
``rise``/``fall``, which the plan lowers to it) and ``next``. Other formulas
(``S``, unbounded future operators, ``U`` over ``[a, b]`` with ``a > 0``) and the Boolean
semantics take the chunk path (:func:`build` returns None). For one stream, formulas in
the fragment of :mod:`mtlfalsify.online.compiled` (plain, arithmetic and constant atoms,
connectives, future ``G``/``F``, bounded ``U``, ``prev`` and ``next``) run compiled
instead; these nodes serve batches of streams and the rest (``H``/``O``, set atoms). The
fast path emits the values that are final before the end of the stream; the monitor keeps
its chunk engine in step (fed in blocks) for ``finish``, ``interval``, ``status`` and
``update_many``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mtlfalsify.online.nodes import Atom, is_plain, plain_robustness
from mtlfalsify.online.scalar_expr import compile_predicate
from mtlfalsify.semantics import _common
from mtlfalsify.semantics.plan import Plan, PlanNode, UnsupportedKind, as_plan, kernels_for
from mtlfalsify.semantics.robustness import _iff, _implies
from mtlfalsify.syntax import ast

INF = math.inf

#: The fast engine forgets the timestamps no node reads every this many samples.
TRIM_AFTER = 4096


class Ops:
    """The elementwise operations for the values of a mode (floats or ``(B,)`` arrays).

    The connectives are the offline engine's (``->``: ``max(-l, r)``; ``<->``: the min of
    both implications); Python's min/max and numpy's pick the same value (up to the sign
    of a zero, which compares equal).
    """

    def __init__(self, batched: bool) -> None:
        self.batched = batched
        if batched:
            self.min, self.max = np.minimum, np.maximum
            self.connectives = {
                "and": np.minimum,
                "or": np.maximum,
                "implies": _implies,
                "iff": _iff,
            }
        else:
            self.min, self.max = min, max
            self.connectives = {"and": min, "or": max, "implies": _implies_float, "iff": _iff_float}


def _implies_float(left: float, right: float) -> float:
    """``max(-left, right)`` (the offline ``_implies``) on floats."""
    negated = -left
    return right if right > negated else negated


def _iff_float(left: float, right: float) -> float:
    """``min(max(-left, right), max(-right, left))`` (the offline ``_iff``) on floats."""
    return min(_implies_float(left, right), _implies_float(right, left))


class Engine:
    """The fast nodes of one monitor and the timestamps they still read.

    Attributes:
        times: Timestamps of the absolute indices ``[base, n)`` (a list, trimmed in blocks).
        sample: The current sample's signals (floats or ``(B,)`` arrays).
    """

    compiled = False  # (:class:`mtlfalsify.online.compiled.CompiledEngine`: True)

    def __init__(self, rows: int) -> None:
        self.rows = rows
        self.root: _Node
        self.nodes: list[_Node] = []
        self.shared: list = []  # (node, node.step) of each node read more than once
        self.wiring: list = []  # (node, its operands' indices in nodes) in plan order
        self.reads: list[int] = []  # how many times each node is read by a parent
        self.atoms: list[_Atom] = []
        self.times: list[float] = []
        self.base = 0
        self.closed = False
        self.sample: dict = {}  # the latest sample's signals, for the plain predicates
        self.trim_at = TRIM_AFTER  # trim() when times holds more
        self.n = 0

    def step(self, time: float) -> list:
        """Take the sample at ``time`` (atoms evaluated already); return the new final values.

        Their timestamps stay readable (``times[index - base]``) until :meth:`trim`.
        """
        self.times.append(time)
        self.n += 1
        return self._run()

    def wire(self) -> None:
        """Connect each node to its operands: a parent steps an operand it alone reads.

        A shared sub-formula (read more than once) is one node, stepped once per sample by
        :meth:`_run` before its parents, which read what it finalised (:meth:`_Node.cached`).
        """
        nodes, reads = self.nodes, self.reads
        for node, operands in self.wiring:
            node.wire(tuple(nodes[c].cached if reads[c] > 1 else nodes[c].step for c in operands))
        self.shared = [
            (node, node.step) for node, count in zip(nodes, reads, strict=True) if count > 1
        ]

    def _run(self) -> list:
        """Step the shared nodes (operands first), then the root, which steps the rest."""
        for node, step in self.shared:
            node.new = step()
        return self.root.step()

    def finish(self) -> list:
        """End the stream: the remaining values, windows truncated at the end (as offline)."""
        self.closed = True
        for atom in self.atoms:
            atom.out = ()
        for node in self.nodes:
            if isinstance(node, _Plain):
                node.step = node.finished
        self.wire()  # (the plain nodes' new step)
        return self._run()

    def time_at(self, index: int) -> float:
        """The timestamp of absolute sample ``index`` (one the nodes still hold)."""
        return self.times[index - self.base]

    def times_between(self, first: int, last: int) -> list:
        """The timestamps of absolute samples ``[first, last)``."""
        return self.times[first - self.base : last - self.base]

    def maybe_trim(self) -> None:
        """Forget the timestamps no node reads any more, in blocks (amortised O(1))."""
        if len(self.times) > self.trim_at:
            need = min(node.need() for node in self.nodes)
            del self.times[: need - self.base]
            self.base = need
            self.trim_at = len(self.times) + TRIM_AFTER


class _Node:
    done = 0
    new: list | tuple = ()  # a shared node: the values its last step finalised

    def wire(self, readers: tuple) -> None:
        """Take the functions that return each operand's new values (:meth:`Engine.wire`)."""

    def cached(self) -> list | tuple:
        """What the last step finalised (how the parents of a shared node read it)."""
        return self.new

    def need(self) -> int:
        """The first absolute index whose timestamp this node still reads."""
        return self.done


class _Atom(_Node):
    """An atom outside the plain form: the chunk engine's atom on the one sample.

    :meth:`evaluate` runs before any state changes (it is where non-finite arithmetic
    raises); :meth:`step` hands the value over.
    """

    def __init__(self, formula, slow: Atom, batched: bool) -> None:
        self.slow = slow
        self.batched = batched
        self.out: list | tuple = ()
        self.done = 0
        self.names = sorted(ast.signals_of(formula))
        predicate = isinstance(formula, ast.Predicate)
        self.scalar = compile_predicate(formula, batched) if predicate else None

    def evaluate(self, sample: dict, time: float) -> None:
        """Compute the value on ``sample`` (raises TraceError for non-finite arithmetic)."""
        if self.scalar is not None:  # compiled arithmetic, the offline floats (scalar_expr.py)
            value = self.scalar(sample)
            if value is not None:
                self.out = [value]
                return
        if self.batched:
            chunk = {k: sample[k][:, None] for k in self.names}
        else:
            chunk = {k: np.array([sample[k]]) for k in self.names}
        value = self.slow.evaluate(chunk, np.array([time]))
        self.out = [value[:, 0].copy() if self.batched else float(value[0, 0])]

    def step(self) -> list:
        """The value of the sample :meth:`evaluate` took (nothing after :meth:`finish`)."""
        out = self.out
        self.done += len(out)
        return out


class _Plain(_Node):
    """A predicate over signals and numbers: computed in :meth:`step` (it cannot fail)."""

    def __init__(self, engine: Engine, formula: ast.Predicate) -> None:
        self.engine = engine
        self.compute = plain_robustness(formula)

    def step(self) -> list:
        """The robustness at the latest sample (``engine.sample``)."""
        self.done += 1
        return [self.compute(self.engine.sample)]

    def finished(self) -> tuple:
        """:meth:`step` after the end of the stream: no more values."""
        return ()


class _Const(_Atom):
    """``true`` / ``false``: +inf / -inf at every sample."""

    def __init__(self, value: float, batched: bool, rows: int) -> None:
        self.value = np.full(rows, value) if batched else value
        self.out = ()
        self.done = 0

    def evaluate(self, sample: dict, time: float) -> None:
        """The constant."""
        self.out = [self.value]


class _Connective(_Node):
    """``!``, ``&``, ``|``, ``->``, ``<->`` as in the offline engine, on the final values."""

    def __init__(self, kind: str, children: tuple, ops: Ops) -> None:
        self.children = children
        self.negate = kind == "not"
        self.combine = ops.connectives[kind] if kind != "not" else None
        self.left: deque = deque()
        self.right: deque = deque()

    def wire(self, readers: tuple) -> None:
        self.read_first, self.read_second = readers[0], readers[-1]

    def step(self) -> list:
        if self.negate:
            out = [-v for v in self.read_first()]
            self.done += len(out)
            return out
        new_left, new_right = self.read_first(), self.read_second()
        left, right, combine = self.left, self.right, self.combine
        if len(new_left) == 1 and len(new_right) == 1:  # the per-sample case
            self.done += 1
            if not left and not right:
                return [combine(new_left[0], new_right[0])]
            left.append(new_left[0])  # (one side lags: at most one deque is not empty)
            right.append(new_right[0])
            return [combine(left.popleft(), right.popleft())]
        left.extend(new_left)
        right.extend(new_right)
        out = []
        while left and right:
            out.append(combine(left.popleft(), right.popleft()))
        self.done += len(out)
        return out


class _Window(_Node):
    """Bounded future ``G``/``F`` over any ``[a, b]``: a two-stack queue of min or max.

    The queue (:class:`_Queue`) holds the child values ``[q_lo, q_hi)``; ``incoming`` the
    child values ``[q_hi, child_done)``.
    """

    def __init__(self, engine: Engine, kind: str, child, interval, ops: Ops) -> None:
        self.engine = engine
        self.child = child
        self.c_lo, self.c_hi = _common.window_constants(interval)
        self.queue = _Queue(ops.min if kind == "min" else ops.max)
        self.identity = INF if kind == "min" else -INF
        self.batched = ops.batched
        self.q_lo = self.q_hi = self.child_done = 0
        self.incoming: deque = deque()

    def need(self) -> int:
        return min(self.done, self.q_lo)

    def wire(self, readers: tuple) -> None:
        (self.read,) = readers

    def step(self) -> list:
        new = self.read()
        if new:
            self.incoming.extend(new)
            self.child_done += len(new)
        engine = self.engine
        times, base, n = engine.times, engine.base, engine.n
        i, c_hi = self.done, self.c_hi
        closed = engine.closed
        last = INF if closed else times[-1]  # closed: every window is complete
        if i >= n or not last > times[i - base] + c_hi:  # no sample past the next window yet
            return []
        c_lo, child_done = self.c_lo, self.child_done
        q_lo, q_hi = self.q_lo, self.q_hi
        incoming, queue = self.incoming, self.queue
        out = []
        while i < n:
            at = times[i - base]
            bound = at + c_hi
            if not last > bound:
                break
            while q_hi < child_done and times[q_hi - base] <= bound:  # j <= hi_i enters
                queue.push(incoming.popleft())
                q_hi += 1
            if not closed and q_hi == child_done and (q_hi == n or not times[q_hi - base] > bound):
                break  # the window's last value is not final yet
            lower = at + c_lo
            if lower < at:
                lower = at
            while q_lo < q_hi and times[q_lo - base] < lower:  # j < lo_i leaves
                queue.pop()
                q_lo += 1
            value = queue.aggregate()
            if value is None:  # an empty window (a fresh array: values are never shared)
                value = np.full(engine.rows, self.identity) if self.batched else self.identity
            out.append(value)
            i += 1
        self.done, self.q_lo, self.q_hi = i, q_lo, q_hi
        return out


class _Until(_Node):
    """Bounded future ``phi U[0, b] psi``: a two-stack queue of clamp compositions.

    ``RU(l, r) = max_{l <= j <= r} min(psi_j, min_{l <= k < j} phi_k)`` is the P part of the
    composition ``(P, Q)`` of the clamps ``(psi_j, phi_j)`` over ``[l, r]``, with
    ``(P1, Q1) o (P2, Q2) = (max(P1, min(Q1, P2)), min(Q1, Q2))``
    (:mod:`mtlfalsify.semantics.until`). The window of i is ``[i, hi_i]``: strict until is
    ``max(psi_i, RU(i + 1, hi_i))``, non-strict ``RU(i, hi_i)`` (the plan has rewritten the
    inclusive one to non-strict). The queue (:class:`_Queue` of compositions) holds the clamps
    ``[q_lo, q_hi)``.
    """

    def __init__(self, engine: Engine, children, interval, ops: Ops, strict: bool) -> None:
        self.engine = engine
        self.children = children
        self.c_hi = _common.window_constants(interval)[1]
        self.min, self.max = mn, mx = ops.min, ops.max
        self.strict = strict
        self.q_lo = self.q_hi = self.child_done = 0
        self.phis: deque = deque()
        self.psis: deque = deque()
        self.incoming: deque = deque()  # clamps (P, Q) of [q_hi, child_done)
        self.own: deque = deque()  # strict: psi of [done, child_done)

        def compose(first: tuple, second: tuple) -> tuple:
            return mx(first[0], mn(first[1], second[0])), mn(first[1], second[1])

        self.queue = _Queue(compose)

    def need(self) -> int:
        return min(self.done, self.q_lo)

    def wire(self, readers: tuple) -> None:
        self.read_phi, self.read_psi = readers

    def step(self) -> list:
        phis, psis = self.phis, self.psis
        new_phi, new_psi = self.read_phi(), self.read_psi()
        if len(new_phi) == 1 and len(new_psi) == 1 and not phis and not psis:
            phi, psi = new_phi[0], new_psi[0]
            self.incoming.append((psi, phi))
            if self.strict:
                self.own.append(psi)
            self.child_done += 1
        else:
            phis.extend(new_phi)
            psis.extend(new_psi)
            while phis and psis:
                phi, psi = phis.popleft(), psis.popleft()
                self.incoming.append((psi, phi))
                if self.strict:
                    self.own.append(psi)
                self.child_done += 1
        engine = self.engine
        times, base, n = engine.times, engine.base, engine.n
        i, c_hi = self.done, self.c_hi
        closed = engine.closed
        last = INF if closed else times[-1]  # closed: every window is complete
        if i >= n or not last > times[i - base] + c_hi:
            return []
        child_done, strict, mx = self.child_done, self.strict, self.max
        q_lo, q_hi = self.q_lo, self.q_hi
        incoming, own, queue = self.incoming, self.own, self.queue
        out = []
        while i < n:
            at = times[i - base]
            bound = at + c_hi
            if not last > bound:
                break
            while q_hi < child_done and times[q_hi - base] <= bound:
                queue.push(incoming.popleft())
                q_hi += 1
            if not closed and q_hi == child_done and (q_hi == n or not times[q_hi - base] > bound):
                break
            first = i + 1 if strict else i
            while q_lo < first:  # (q_lo < q_hi: the window holds i)
                queue.pop()
                q_lo += 1
            total = queue.aggregate()
            value = -INF if total is None else total[0]
            out.append(mx(value, own.popleft()) if strict else value)
            i += 1
        self.done, self.q_lo, self.q_hi = i, q_lo, q_hi
        return out


class _Queue:
    """A sliding window of an associative operation: push at the back, pop at the front.

    Two stacks: the front holds the suffix aggregates of the older values, the back list
    the newer ones and their running aggregate, so each value costs O(1) amortised ``op``
    calls; ``aggregate()`` is ``op`` over the held values in order, or None when empty.
    ``op`` is min or max (``G``, ``F``, ``H``, ``O``) or the clamp composition (``U``).
    """

    def __init__(self, op) -> None:
        self.op = op
        self.front: list = []
        self.back: list = []
        self.back_total = None

    def push(self, value) -> None:
        self.back.append(value)
        total = self.back_total
        self.back_total = value if total is None else self.op(total, value)

    def pop(self) -> None:
        if not self.front:
            op, total, front = self.op, None, self.front
            for value in reversed(self.back):
                total = value if total is None else op(value, total)
                front.append(total)
            self.back = []
            self.back_total = None
        self.front.pop()

    def aggregate(self):
        front, total = self.front, self.back_total
        if front:
            return front[-1] if total is None else self.op(front[-1], total)
        return total


class _Past(_Node):
    """``H``/``O``, bounded or not: final at once."""

    def __init__(self, engine: Engine, kind, child, interval, ops: Ops) -> None:
        self.engine = engine
        self.child = child
        self.c_lo, self.c_hi = _common.window_constants(interval)
        self.bounded = not math.isinf(self.c_hi)
        self.op = ops.min if kind == "min" else ops.max
        self.ops = ops
        self.identity = INF if kind == "min" else -INF
        self.queue = _Queue(self.op)
        self.total = None  # unbounded: the aggregate of every value that entered
        self.done = 0
        self.q_lo = 0
        self.q_hi = 0
        self.waiting: deque = deque()  # child values [q_hi, done) not yet old enough

    def need(self) -> int:
        return min(self.done, self.q_lo if self.bounded else self.q_hi)

    def wire(self, readers: tuple) -> None:
        (self.read,) = readers

    def step(self) -> list:
        new = self.read()
        engine = self.engine
        times, base = engine.times, engine.base
        c_lo, c_hi = self.c_lo, self.c_hi
        queue, waiting = self.queue, self.waiting
        out = []
        for value in new:
            i = self.done
            waiting.append(value)
            minus = -times[i - base]
            newest = minus + c_lo  # j enters once -t_j >= -t_i + c_lo
            q_hi = self.q_hi
            while q_hi <= i and -times[q_hi - base] >= newest:
                entering = waiting.popleft()
                if self.bounded:
                    queue.push(entering)
                else:
                    self.total = entering if self.total is None else self.op(self.total, entering)
                q_hi += 1
            self.q_hi = q_hi
            if self.bounded:
                oldest = minus + c_hi  # j stays while -t_j <= -t_i + c_hi
                q_lo = self.q_lo
                while q_lo < q_hi and -times[q_lo - base] > oldest:
                    queue.pop()
                    q_lo += 1
                self.q_lo = q_lo
                result = queue.aggregate()
            else:
                result = self.total
            if result is None:
                result = np.full(engine.rows, self.identity) if self.ops.batched else self.identity
            out.append(result)
            self.done = i + 1
        return out


class _Previous(_Node):
    """``prev``: the operand's value one sample back, ``+inf`` at the first sample.

    The value at sample i is emitted once sample i has arrived and the operand's value at
    i - 1 is final (``held``: the operand's final values not emitted yet, oldest first).
    """

    def __init__(self, engine: Engine, ops: Ops) -> None:
        self.engine = engine
        self.first = np.full(engine.rows, INF) if ops.batched else INF
        self.held: deque = deque()
        self.done = 0

    def wire(self, readers: tuple) -> None:
        (self.read,) = readers

    def step(self) -> list:
        held = self.held
        held.extend(self.read())
        out = []
        arrived = self.engine.n
        while self.done < arrived:
            if self.done == 0:
                out.append(self.first)
            elif held:
                out.append(held.popleft())
            else:
                break
            self.done += 1
        return out


def _previous(node: PlanNode, children: list, context: _Build):
    return _Previous(context.engine, context.ops)


class _Next(_Node):
    """``next``: the operand's value one sample ahead, ``+inf`` at the last sample.

    The value at sample i is emitted once the operand's value at i + 1 is final; the last
    sample's (``+inf``, the weak ``next``) once the stream has ended and the operand's last
    value is final. The operand's value at sample 0 is read by no sample.
    """

    def __init__(self, engine: Engine, ops: Ops) -> None:
        self.engine = engine
        self.last = np.full(engine.rows, INF) if ops.batched else INF
        self.child_done = 0

    def wire(self, readers: tuple) -> None:
        (self.read,) = readers

    def step(self) -> list:
        new = self.read()
        out = list(new[1:]) if self.child_done == 0 else list(new)
        self.child_done += len(new)
        self.done = max(self.child_done - 1, 0)
        engine = self.engine
        if engine.closed and self.child_done == engine.n > self.done:
            out.append(self.last)
            self.done = engine.n
        return out


def _next(node: PlanNode, children: list, context: _Build):
    return _Next(context.engine, context.ops)


def _const(node: PlanNode, children: list, context: _Build):
    return _Const(INF if node.formula.value else -INF, context.batched, context.rows)


def _predicate(node: PlanNode, children: list, context: _Build):
    formula = node.formula
    if is_plain(formula) and ast.signals_of(formula):
        return _Plain(context.engine, formula)
    return _atom(node, children, context)  # (number op number: the chunk atom broadcasts it)


def _atom(node: PlanNode, children: list, context: _Build):
    formula = node.formula
    slow = Atom(formula, context.rows, _common.single_use([formula]))
    return _Atom(formula, slow, context.batched)


def _connective(node: PlanNode, children: list, context: _Build):
    return _Connective(node.kind, tuple(children), context.ops)


def _future_window(node: PlanNode, children: list, context: _Build):
    if math.isinf(node.interval.hi):
        return None  # final only at the end of the stream: the chunk path
    return _Window(context.engine, node.op.reduce, children[0], node.interval, context.ops)


def _until(node: PlanNode, children: list, context: _Build):
    interval = node.interval
    if math.isinf(interval.hi) or interval.lo - _common.TIME_TOLERANCE > 0.0:
        return None  # unbounded, or a window not starting at i: the chunk path
    strict = node.until == "strict"
    return _Until(context.engine, tuple(children), interval, context.ops, strict)


def _past_window(node: PlanNode, children: list, context: _Build):
    return _Past(context.engine, node.op.reduce, children[0], node.interval, context.ops)


class _Build:
    """What the kernels of :data:`KERNELS` read while one engine is built."""

    def __init__(self, engine: Engine, ops: Ops, rows: int) -> None:
        self.engine, self.ops = engine, ops
        self.rows, self.batched = rows, ops.batched


#: The per-sample kernel of each kind of :data:`mtlfalsify.semantics.plan.OPS` it runs; a
#: kernel returns None for parameters outside the fragment (unbounded future windows, until
#: windows not starting at 0). ``since`` has none: such a formula takes the chunk path.
KERNELS = {
    "const": _const,
    "predicate": _predicate,
    "inset": _atom,
    "not": _connective,
    "and": _connective,
    "or": _connective,
    "implies": _connective,
    "iff": _connective,
    "always": _future_window,
    "eventually": _future_window,
    "until": _until,
    "historically": _past_window,
    "once": _past_window,
    "prev": _previous,
    "next": _next,
}


def build(formula: ast.Formula | Plan, rows: int, until: str, batched: bool):
    """The fast engine for ``formula`` (or its plan), or None when it is outside the fragment.

    One node per plan node (a shared sub-formula is built and stepped once).
    """
    plan = as_plan(formula, until)
    try:
        table = kernels_for(plan, KERNELS, "per-sample")
    except UnsupportedKind:
        return None
    ops = Ops(batched)
    engine = Engine(rows)
    context = _Build(engine, ops, rows)
    nodes: list = []
    for node, kernel in table:
        made = kernel(node, [nodes[c] for c in node.children], context)
        if made is None:
            return None
        nodes.append(made)
    engine.root = nodes[-1]
    engine.nodes = nodes
    engine.wiring = [(made, node.children) for made, (node, _) in zip(nodes, table, strict=True)]
    engine.reads = [0] * len(nodes)
    for node, _ in table:
        for c in node.children:
            engine.reads[c] += 1
    engine.wire()
    engine.atoms = [node for node in nodes if isinstance(node, _Atom)]
    return engine
