"""The fast robustness engine: compile a formula once, evaluate it on many (batched) traces.

:func:`compile_formula` turns a resolved formula into a :class:`Monitor`: a list of
instructions in evaluation order, one per node of its plan (:mod:`mtlfalsify.semantics.plan`:
the *distinct* sub-formulas, which compare structurally, so a sub-formula written twice is
evaluated once per call; a table ``{kind: kernel}`` builds them), with signal-free sub-formulas
(``true``, ``1 < 2``, their Boolean combinations) folded to constants at compile time.
Evaluation has no Python loop over samples or traces: predicates are numpy expressions,
``G``/``F``/``H``/``O`` are sliding-window min/max (:mod:`~mtlfalsify.semantics.windows`),
``U``/``S`` the clamp-composition kernels of :mod:`~mtlfalsify.semantics.until`, and every
operation runs along the last axis, so a ``(B, T)`` batch costs one pass.

The semantics is exactly that of :mod:`mtlfalsify.semantics.reference` (the paper's eq. (4)
with the boundary rules of issue 2): every value is a min/max of the same floats, so the two
engines agree bit for bit, which the differential tests assert.

>>> from mtlfalsify.syntax import ast
>>> from mtlfalsify.trace import Trace
>>> monitor = compile_formula(ast.Always(ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))))
>>> monitor.robustness_signal(Trace([0, 1, 2], {"x": [3.0, 1.0, 2.0]}))
array([1., 1., 2.])
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.semantics import _common
from mtlfalsify.semantics._common import UNTIL_VARIANTS
from mtlfalsify.semantics.plan import FLIPPED, Plan, PlanNode, as_plan, kernels_for
from mtlfalsify.semantics.until import until_signal
from mtlfalsify.semantics.windows import Windows, future_windows, window_reduce
from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace

__all__ = ["UNTIL_VARIANTS", "Monitor", "compile_formula"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Value = FloatArray | float


@dataclass
class _Context:
    """Per-call state: the trace, the semantics (robustness or +-1 truth), and caches."""

    trace: Trace
    truth: bool
    scratch: frozenset[ast.Expr] = frozenset()
    expressions: dict[ast.Expr, FloatArray | float] = field(default_factory=dict)
    windows: dict[tuple[float, float, bool], Windows] = field(default_factory=dict)
    reversed_times: FloatArray | None = None

    def window(self, interval: ast.Interval, past: bool) -> Windows:
        """Windows of ``interval`` (future, or past = future of the reversed trace), cached."""
        c_lo, c_hi = _common.window_constants(interval)
        key = (c_lo, c_hi, past)
        if key not in self.windows:
            self.windows[key] = future_windows(self._times(past), c_lo, c_hi)
        return self.windows[key]

    def _times(self, past: bool) -> FloatArray:
        if not past:
            return self.trace.times
        if self.reversed_times is None:
            self.reversed_times = -self.trace.times[::-1]
        return self.reversed_times

    def expr(self, expr: ast.Expr) -> FloatArray | float:
        return _common.evaluate_expr(
            expr, self.trace, self.trace.times, self.expressions, self.scratch
        )


Instruction = Callable[[list[Value], _Context], Value]


class Monitor:
    """A compiled formula; evaluate it with :meth:`robustness_signal` on any trace.

    Attributes:
        formula: The resolved formula it was compiled from.
        until: The until/since variant (one of :data:`UNTIL_VARIANTS`).
        signals: The names of the signals the formula reads.
    """

    def __init__(self, formula: ast.Formula | Plan, until: str) -> None:
        self.until = _common.check_until_variant(until)
        self.plan = as_plan(formula, self.until)  # (inclusive until: lowered to non-strict)
        self.formula = self.plan.formula
        self.signals: frozenset[str] = self.plan.signals
        self._program: list[Instruction] = []
        self._constants: dict[int, tuple[float, float]] = {}
        # one instruction per plan node, in its order: the slot of a node is its plan index
        for node, kernel in kernels_for(self.plan, _KERNELS, "numpy"):
            kernel(self, node, node.children)
        self._output = len(self._program) - 1
        self._slots: dict[ast.Formula, int] = dict(self.plan.index)
        self._fused_negations = self.plan.fused  # predicate -> its fused negation
        atoms = [n.formula for n in self.plan.nodes if n.kind in ("predicate", "inset")]
        self._scratch = _common.single_use(atoms)
        # an atom and its complement (x <= 0, x > 0; a set and "not in" it) change truth
        # together: one slot per pair
        atom_slots: dict[ast.Formula, int] = {}
        for slot, n in enumerate(self.plan.nodes):
            if n.kind in ("predicate", "inset") and slot not in self._constants:
                atom_slots.setdefault(_complement_pair(n.formula), slot)
        self._atom_slots = list(atom_slots.values())

    def __repr__(self) -> str:
        return f"Monitor({self.formula!r}, until={self.until!r})"

    def robustness_signal(self, trace: Trace) -> FloatArray:
        """Robustness at every sample: float64 ``(T,)``, or ``(B, T)`` for a batched trace.

        Raises:
            TraceError: For a missing signal or a non-finite arithmetic value.
        """
        return self._run(trace, truth=False)

    def satisfaction_signal(self, trace: Trace) -> BoolArray:
        """Boolean semantics at every sample (a predicate holds by its comparison)."""
        return self._run(trace, truth=True) > 0.0

    def atom_switches(self, trace: Trace) -> NDArray[np.int64]:
        """How often the formula's atoms change truth value along the trace.

        ``s = sum over atoms a of #{i in 1..T-1 : [a holds at i] != [a holds at i-1]}``, over
        the distinct atoms (predicates and set memberships; ``!(a <= b)`` and ``a > b`` count
        once), with the Boolean semantics of :meth:`satisfaction_signal`. A spec whose
        robustness is flat (``abs(gear - 4) < 0.5`` is +-0.5 on every input) ranks nothing, and
        the falsifiers then rank by ``s`` instead (:mod:`mtlfalsify.falsify.cross_entropy`):
        a trace whose atoms switch more often exercises more of the formula's cases.

        Returns:
            int64 ``()`` for a single trace, ``(B,)`` for a batch; 0 for a formula with no
            atom or a trace of one sample.
        """
        trace.require(self.signals)
        context = _Context(trace, True, self._scratch)
        switches = np.zeros(self._shape(trace)[:-1], dtype=np.int64)
        for slot in self._atom_slots:
            # an atom's instruction reads no register: evaluated alone, in truth mode
            holds = self._shaped(self._program[slot]([], context), trace) > 0.0
            switches += np.count_nonzero(holds[..., 1:] != holds[..., :-1], axis=-1)
        return switches

    # ------------------------------------------------------------------ evaluation

    def subformula_signals(self, trace: Trace) -> dict[ast.Formula, FloatArray]:
        """Robustness signal of every distinct sub-formula (the root included), by node.

        Diagnostics use it to follow the arg-min/arg-max chain; nodes compare structurally,
        so a sub-formula written twice has one entry. Arrays are read-only views.
        """
        registers = self._registers(trace, truth=False)
        signals = {
            node: _readonly(self._shaped(registers[slot], trace))
            for node, slot in self._slots.items()
        }
        for predicate, negation in self._fused_negations.items():
            # rho(p) = -rho(!p) exactly (IEEE subtraction is antisymmetric)
            signals.setdefault(predicate, _readonly(np.negative(signals[negation])))
        return signals

    def _run(self, trace: Trace, *, truth: bool) -> FloatArray:
        registers = self._registers(trace, truth=truth)
        out = registers[self._output]
        if (
            isinstance(out, np.ndarray)
            and out.flags.owndata
            and out.flags.writeable
            and out.shape == self._shape(trace)
        ):
            return out  # computed by this call and referenced nowhere else: no copy needed
        # otherwise (trace data, a constant, a view) the caller gets its own writable copy
        return np.array(self._shaped(out, trace), dtype=np.float64)

    def _registers(self, trace: Trace, *, truth: bool) -> list[Value]:
        trace.require(self.signals)
        context = _Context(trace, truth, self._scratch)
        registers: list[Value] = []
        for instruction in self._program:
            registers.append(instruction(registers, context))
        return registers

    @staticmethod
    def _shape(trace: Trace) -> tuple[int, ...]:
        return (len(trace),) if trace.batch_size is None else (trace.batch_size, len(trace))

    def _shaped(self, value: Value, trace: Trace) -> FloatArray:
        return np.broadcast_to(np.asarray(value, np.float64), self._shape(trace))

    # ------------------------------------------------------------------ compilation

    def _emit(self, instruction: Instruction) -> int:
        self._program.append(instruction)
        return len(self._program) - 1

    def _constant(self, robustness: float, truth: float) -> int:
        slot = self._emit(lambda _r, ctx: truth if ctx.truth else robustness)
        self._constants[slot] = (robustness, truth)
        return slot

    # ------------------------------------------------------------------ kernels (by kind)

    def _const(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        value = math.inf if node.formula.value else -math.inf
        return self._constant(value, value)

    def _not(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        (child,) = operands
        if child in self._constants:
            rob, tru = self._constants[child]
            return self._constant(-rob, -tru)
        return self._emit(lambda r, _c: np.negative(r[child]))

    def _connective(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        left, right = operands
        combine = _CONNECTIVES[node.kind]
        if left in self._constants and right in self._constants:
            (lr, lt), (rr, rt) = self._constants[left], self._constants[right]
            return self._constant(float(combine(lr, rr)), float(combine(lt, rt)))
        return self._emit(lambda r, _c: combine(r[left], r[right]))

    def _atom(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        atom = node.formula
        if not ast.signals_of(atom):  # e.g. `1 < 2`: fold now (errors surface at compile)
            empty = Trace([0.0], {})
            rob = _scalar(_evaluate_atom(atom, _Context(empty, False)))
            tru = _scalar(_evaluate_atom(atom, _Context(empty, True)))
            return self._constant(rob, tru)
        return self._emit(lambda _r, ctx: _evaluate_atom(atom, ctx))

    def _window(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        (child,) = operands
        past = node.op.temporal == "past"
        op = np.minimum if node.op.reduce == "min" else np.maximum
        interval = node.interval

        def run(r: list[Value], ctx: _Context) -> Value:
            values = _full(r[child], ctx.trace)
            windows = ctx.window(interval, past)
            if past:
                return window_reduce(values[..., ::-1], windows, op)[..., ::-1]
            return window_reduce(values, windows, op)

        return self._emit(run)

    def _until(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        left, right = operands
        past = node.op.temporal == "past"
        interval = node.interval
        strict = node.until == "strict"

        def run(r: list[Value], ctx: _Context) -> Value:
            phi, psi = _full(r[left], ctx.trace), _full(r[right], ctx.trace)
            windows = ctx.window(interval, past)
            if past:
                return until_signal(phi[..., ::-1], psi[..., ::-1], windows, strict)[..., ::-1]
            return until_signal(phi, psi, windows, strict)

        return self._emit(run)

    def _shift(self, node: PlanNode, operands: tuple[int, ...]) -> int:
        (child,) = operands
        step = shift_step(node.kind)

        def run(r: list[Value], _ctx: _Context) -> Value:
            return shifted(_full(r[child], _ctx.trace), step)

        return self._emit(run)


def shift_step(kind: str) -> int:
    """The sample offset a shift kind reads: ``prev`` -1, ``next`` +1."""
    return -1 if kind == "prev" else 1


def shifted(values: FloatArray, step: int) -> FloatArray:
    """``values`` along the last axis read ``step`` samples away (``prev``: -1, ``next``: +1).

    The sample with no such neighbour (the first for ``prev``, the last for ``next``) gets
    ``+inf``: rtamt's weak ``prev``/``next``, the identity of ``&``.
    """
    out = np.empty(values.shape)
    if step < 0:
        out[..., 1:] = values[..., :-1]
        out[..., :1] = math.inf
    else:
        out[..., :-1] = values[..., 1:]
        out[..., -1:] = math.inf
    return out


def compile_formula(formula: ast.Formula | Plan, *, until: str = "strict") -> Monitor:
    """Compile a resolved formula (or its plan for ``until``) into a reusable :class:`Monitor`.

    Args:
        formula: A resolved formula (constants folded, ``let`` inlined), or its plan.
        until: The until/since variant: ``"strict"`` (the paper's, default),
            ``"non-strict"`` (rtamt) or ``"inclusive"`` (stlrom, mtl).

    Raises:
        ConfigError: For an unknown ``until`` variant (with a suggestion).
    """
    return Monitor(formula, until)


def _evaluate_atom(node: ast.Predicate | ast.InSet, ctx: _Context) -> Value:
    """A predicate's robustness (or +-1 truth), from the shared arithmetic of both engines."""
    if isinstance(node, ast.Predicate):
        left, right = ctx.expr(node.left), ctx.expr(node.right)
        if ctx.truth:
            return _common.predicate_truth(node.op, left, right)
        children = (node.left, node.right)
        out = _common.reusable_operand(children, [left, right], ctx.scratch)
        return _common.predicate_robustness(node.op, left, right, out)
    coordinates = [ctx.expr(a) for a in node.args]
    shape = np.broadcast_shapes(*(np.shape(c) for c in coordinates), (len(ctx.trace),))
    points = _common.stack_points(coordinates, shape)
    return (_common.set_truth if ctx.truth else _common.set_robustness)(node, points)


def _complement_pair(atom: ast.Formula) -> ast.Formula:
    """One name for an atom and its complement (they change truth together).

    ``a < b`` -> ``a >= b``, ``a <= b`` -> ``a > b``, a ``not in`` set -> its ``in``; any
    other atom is its own.
    """
    if isinstance(atom, ast.Predicate) and atom.op in ("<", "<="):
        return ast.Predicate(FLIPPED[atom.op], atom.left, atom.right)
    if isinstance(atom, ast.InSet) and atom.negated:
        return dataclasses.replace(atom, negated=False)
    return atom


def _full(value: Value, trace: Trace) -> FloatArray:
    """Broadcast a (possibly constant) value to at least ``(T,)`` for the temporal kernels."""
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        return np.full(len(trace), float(array))
    return array


def _readonly(array: FloatArray) -> FloatArray:
    view = array.view()
    view.setflags(write=False)
    return view


def _scalar(value: Value) -> float:
    return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])


def _implies(left: Value, right: Value) -> Value:
    return np.maximum(np.negative(left), right)


def _iff(left: Value, right: Value) -> Value:
    return np.minimum(_implies(left, right), _implies(right, left))


_CONNECTIVES: dict[str, Callable[[Value, Value], Value]] = {
    "and": np.minimum,
    "or": np.maximum,
    "implies": _implies,
    "iff": _iff,
}

#: The numpy kernel of every kind of :data:`mtlfalsify.semantics.plan.OPS`.
_KERNELS = {
    "const": Monitor._const,
    "predicate": Monitor._atom,
    "inset": Monitor._atom,
    "not": Monitor._not,
    "and": Monitor._connective,
    "or": Monitor._connective,
    "implies": Monitor._connective,
    "iff": Monitor._connective,
    "always": Monitor._window,
    "eventually": Monitor._window,
    "until": Monitor._until,
    "historically": Monitor._window,
    "once": Monitor._window,
    "since": Monitor._until,
    "prev": Monitor._shift,
    "next": Monitor._shift,
}
