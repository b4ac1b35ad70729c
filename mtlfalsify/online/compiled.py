"""The fast path for one stream, compiled: one numba call per sample, or per chunk.

:mod:`mtlfalsify.online.fast` steps one Python object per sub-formula per sample; for one
stream of Python floats this module runs the same node rules compiled
(:mod:`mtlfalsify.online.compiled_kernels`, imported at a compiled engine's first call), so a
sample costs one call and not a few microseconds per node, and a chunk of
:meth:`~mtlfalsify.online.OnlineMonitor.update_many` costs one call with one tight pass per
node. The fragment: predicates over signals and numbers, predicates with arithmetic that
:func:`~mtlfalsify.online.scalar_expr.compile_predicate` compiles, ``true``/``false`` and
signal-free predicates, the connectives, future ``G``/``F`` over any interval (bounded or
not: an unbounded one is final at :meth:`~CompiledEngine.finish`), bounded ``U`` over
``[0, b]`` (every until variant), ``prev`` (so ``rise``/``fall``) and ``next``; other
formulas (``H``/``O``/``S``, set atoms, other until windows) keep the Python nodes and the
chunk engine (:func:`build` returns None).

An arithmetic atom is a plain node reading a *derived slot*: a slot after the signals'
in ``params[0]`` (per sample) or a row after theirs in a chunk's values, which the monitor
fills before the kernel runs -- per sample with the atom's compiled function (None: a
sample offline rejects, which the monitor hands to the chunk path for the located error
before anything is taken), per chunk with the offline atom evaluation
(:meth:`mtlfalsify.online.nodes.Atom.evaluate`). A signal-free atom is a plain node of its
constant value (computed once by the offline atom).

The rules and their float operations are exactly those of :mod:`mtlfalsify.online.fast`
(windows decided by the offline comparisons ``t_i + c_lo <= t_j <= t_i + c_hi``, values
final once a sample past the window has arrived, until by the two-stack queue of clamp
compositions, min and max as Python's ``min``/``max`` pick them); ``G``/``F`` keep a
monotone wedge of window indices instead of a two-stack queue -- the same minimum or
maximum of the same floats. Every node writes its values into a ring indexed by absolute
sample index (``index & mask``), read by its parents; the rings keep the samples
``[need, n)`` that some node still reads, and double (:meth:`CompiledEngine._grow`) before a
call would overwrite one of them, so memory is O(window + chunk), as for the chunk engine.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import TraceError
from mtlfalsify.online.fast import _Atom
from mtlfalsify.online.nodes import Atom, is_plain
from mtlfalsify.semantics import _common
from mtlfalsify.semantics.plan import Plan, PlanNode, UnsupportedKind, as_plan, kernels_for
from mtlfalsify.syntax import ast

FloatArray = NDArray[np.float64]

#: The rings' initial size (a power of two); they double when a window outgrows them.
INITIAL_CAPACITY = 1024

# node kinds
PLAIN, NOT, AND, OR, IMPLIES, IFF, WINDOW, UNTIL, PREV, NEXT = range(10)
# plain predicate arithmetic: right - left, left - right, left, -|left - right|
RIGHT_MINUS_LEFT, LEFT_MINUS_RIGHT, LEFT, MINUS_DISTANCE = range(4)
# until variants (the plan has rewritten the inclusive one to non-strict)
STRICT, NON_STRICT = range(2)

# the columns of a node's row in the int table ``state`` (row 0: the stream)
KIND, CHILD_A, CHILD_B, DONE, ROW, Q_LO, Q_HI, HEAD, TAIL, AUX, SIG_A, SIG_B, FRONT, BACK, TOTAL = (
    range(15)
)
WEDGE = 15  # a window node's row of ``wedges``
STATE_COLUMNS = 16
# the columns of a node's row in the float table ``params`` (row 0: the sample's signals)
C_LO, C_HI, NUM_A, NUM_B, TOTAL_P, TOTAL_Q = range(6)
# the stream's row 0 of ``state``: samples taken, whether the stream ended, mask, root id,
# the ring size a refused call needed
N, CLOSED, MASK, ROOT, SPAN = range(5)


class CompiledEngine:
    """The compiled per-sample engine of one formula over one stream.

    It offers what the monitor reads of :class:`mtlfalsify.online.fast.Engine`: ``atoms``
    (the arithmetic atoms), :meth:`finish`, ``root.done``, :meth:`times_between`; and, for
    the compiled per-sample call (:mod:`mtlfalsify.online.stepper`, which steps the kernel
    itself) and the chunks, :attr:`slots`, :attr:`derived`, :attr:`offline_atoms` and
    :meth:`take_many`.

    Attributes:
        rings: Float rings ``(rows, capacity)``: row 0 the timestamps, then each node's values
            (an until node has four more rows: its front and back stacks, P and Q parts).
        wedges: Int rings ``(rows, capacity)``: the wedge of window indices of each window node.
        state: Int table ``(1 + nodes, STATE_COLUMNS)``; params: float table.
        derived: ``(slot, compiled function)`` of each arithmetic atom, for the monitor.
        offline_atoms: The arithmetic atoms' chunk evaluators, in slot order.
    """

    compiled = True

    def __init__(self, nodes: list[dict], signals: tuple[str, ...], atoms: list[_Atom]) -> None:
        self.signals = signals
        self.atoms = atoms
        first = len(signals)
        self.derived = tuple((first + d, atom.scalar) for d, atom in enumerate(atoms))
        self.offline_atoms = [atom.slow for atom in atoms]
        self.root = self  # (``root.done``, as the Python engine's root node)
        self.done = 0
        count = len(nodes)
        self.state = np.zeros((1 + count, STATE_COLUMNS), np.int64)
        self.params = np.zeros((1 + count, max(6, first + len(atoms))), np.float64)
        self._kinds = np.array([node["kind"] for node in nodes], np.int64)
        rows = 1  # (row 0 of the rings: the timestamps)
        for k, node in enumerate(nodes, start=1):
            row, children = self.state[k], node.get("children", ())
            row[KIND], row[AUX], row[ROW] = node["kind"], node.get("aux", 0), rows
            row[CHILD_A], row[CHILD_B] = (*children, 0, 0)[:2]
            row[SIG_A], row[SIG_B] = node.get("signals", (-1, -1))
            self.params[k, NUM_A], self.params[k, NUM_B] = node.get("numbers", (0.0, 0.0))
            self.params[k, C_LO], self.params[k, C_HI] = node.get("window", (0.0, 0.0))
            rows += 5 if node["kind"] == UNTIL else 1
        windows = np.flatnonzero(self._kinds == WINDOW)
        self.state[windows + 1, WEDGE] = np.arange(windows.size)
        self.state[0, ROOT] = count
        self.state[0, MASK] = INITIAL_CAPACITY - 1
        self._root_row = int(self.state[count, ROW])
        self.rings = np.zeros((rows, INITIAL_CAPACITY))
        self.wedges = np.zeros((max(windows.size, 1), INITIAL_CAPACITY), np.int64)
        self.slots = self.params[0]  # the current sample's signals, then the derived slots
        # the numba kernels load at the first call (a monitor whose chunks take the chunk
        # engine, as an unbounded formula's do in the CLI, never loads numba)
        self._step_kernel = functools.partial(self._load_kernels, "step_kernel")
        self._chunk_kernel = functools.partial(self._load_kernels, "chunk_kernel")
        self.valid_chunk = functools.partial(self._load_kernels, "valid_chunk")
        self.named_slots = tuple(enumerate(signals))

    def _load_kernels(self, name: str, *args):
        """Put the numba kernels in place of their stand-ins, then make the call for ``name``.

        ``valid_chunk(times, last, values) -> bool`` is the monitor's one-pass chunk check.
        """
        from mtlfalsify.online import compiled_kernels  # (numba: only for a compiled formula)

        self._step_kernel = compiled_kernels.step_kernel
        self._chunk_kernel = compiled_kernels.chunk_kernel
        self.valid_chunk = compiled_kernels.valid_chunk
        return getattr(compiled_kernels, name)(*args)

    # ----------------------------------------------------------------- the monitor's view

    def take_many(self, times: FloatArray, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Take a validated chunk.

        Args:
            times: The chunk's timestamps.
            values: One row per signal, in :attr:`signals` order, then one per derived slot
                (the values of :attr:`offline_atoms` on the chunk).

        Returns:
            The times and values of the root values that became final.
        """
        while True:
            count = self._chunk_kernel(
                self.rings, self.wedges, self.state, self.params, times, values
            )
            if count >= 0:
                break
            self._grow()
        first = self.done
        self.done += count
        return self._between(0, first, self.done), self._between(self._root_row, first, self.done)

    def taken(self) -> int:
        """How many samples the engine has taken (the absolute index of the next one)."""
        return int(self.state[0, N])

    def finish(self) -> FloatArray:
        """End the stream: the remaining root values, windows truncated at the end."""
        self.state[0, CLOSED] = 1
        count = self._step_kernel(self.rings, self.wedges, self.state, self.params, 0.0)[0]
        self.done += count
        return self.values_between(self.done - count, self.done)

    def values_between(self, first: int, last: int) -> FloatArray:
        """The root values of absolute samples ``[first, last)`` (a new array)."""
        return self._between(self._root_row, first, last)

    def times_between(self, first: int, last: int) -> FloatArray:
        """The timestamps of absolute samples ``[first, last)`` (a new array)."""
        return self._between(0, first, last)

    def _between(self, row: int, first: int, last: int) -> FloatArray:
        """Ring ``row``'s entries of absolute samples ``[first, last)``, a new array.

        (At most two slices: the run up to the ring's end and the one from its start; a
        chunk nearly as long as the ring wraps on most calls, and an index array of the
        run cost several microseconds more.)
        """
        ring = self.rings[row]
        at, count = first & self._mask(), last - first
        if at + count <= ring.size:  # (one run of the ring: a slice's copy)
            return ring[at : at + count].copy()
        return np.concatenate((ring[at:], ring[: at + count - ring.size]))

    def _mask(self) -> int:
        return self.rings.shape[1] - 1

    # ----------------------------------------------------------------- growth

    def _grow(self) -> None:
        """Double the rings until the refused call fits, each live entry moved to its index."""
        old_capacity = self.rings.shape[1]
        capacity = 2 * old_capacity
        while capacity <= self.state[0, SPAN] + 1:
            capacity *= 2
        old_mask, mask = old_capacity - 1, capacity - 1
        n = int(self.state[0, N])
        indices = np.arange(max(0, n - old_capacity), n)  # every index a ring can hold
        rings = np.zeros((self.rings.shape[0], capacity))
        is_ring = np.ones(self.rings.shape[0], bool)  # (until stacks are plain stacks)
        for k, kind in enumerate(self._kinds, start=1):
            if kind == UNTIL:
                is_ring[self.state[k, ROW] + 1 : self.state[k, ROW] + 5] = False
        for r in range(self.rings.shape[0]):
            if is_ring[r]:
                rings[r, indices & mask] = self.rings[r, indices & old_mask]
            else:
                rings[r, :old_capacity] = self.rings[r]
        wedges = np.zeros((self.wedges.shape[0], capacity), np.int64)
        for k in np.flatnonzero(self._kinds == WINDOW):
            row, head, tail = (
                self.state[k + 1, WEDGE],
                self.state[k + 1, HEAD],
                self.state[k + 1, TAIL],
            )
            positions = np.arange(head, tail)
            wedges[row, positions & mask] = self.wedges[row, positions & old_mask]
        self.rings, self.wedges = rings, wedges
        self.state[0, MASK] = mask


def build(formula: ast.Formula | Plan, until: str) -> CompiledEngine | None:
    """The compiled engine of ``formula`` (or its plan) for one stream; None outside the fragment.

    One compiled node per plan node (a shared sub-formula is one ring read by every parent).
    (A formula that reads no signal keeps the Python nodes: a chunk of it has no rows.)
    """
    plan = as_plan(formula, until)
    signals = tuple(sorted(plan.signals))
    if not signals:
        return None
    try:
        table = kernels_for(plan, KERNELS, "compiled")
    except UnsupportedKind:
        return None
    context = _Build({name: j for j, name in enumerate(signals)})
    nodes: list[dict] = []
    try:
        for node, kernel in table:
            ids = tuple(c + 1 for c in node.children)  # the operands' ids, 1-based
            nodes.append(kernel(node, ids, context))
    except _Unsupported:
        return None
    return CompiledEngine(nodes, signals, context.atoms)


class _Build:
    """What the kernels of :data:`KERNELS` read and add to while one engine is built."""

    def __init__(self, index: dict[str, int]) -> None:
        self.index = index  # signal name -> slot
        self.atoms: list[_Atom] = []  # the arithmetic atoms, in derived-slot order


def _predicate(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
    formula = node.formula
    if is_plain(formula) and ast.signals_of(formula):
        return _plain(formula, context.index)
    return _derived(formula, len(context.index), context.atoms)


def _const(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
    return _derived(node.formula, len(context.index), context.atoms)


def _connective(code: int):
    def make(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
        return {"kind": code, "children": ids}

    return make


def _window(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
    minimum = int(node.op.reduce == "min")  # 1: min (G), 0: max (F)
    return {"kind": WINDOW, "aux": minimum, "children": ids, "window": node.window}


def _until(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
    interval = node.interval
    if math.isinf(interval.hi) or interval.lo - _common.TIME_TOLERANCE > 0.0:
        raise _Unsupported
    variant = STRICT if node.until == "strict" else NON_STRICT
    return {"kind": UNTIL, "aux": variant, "children": ids, "window": node.window}


def _shift(code: int):
    def make(node: PlanNode, ids: tuple[int, ...], context: _Build) -> dict:
        return {"kind": code, "children": ids}

    return make


#: The compiled kernel of each kind of :data:`mtlfalsify.semantics.plan.OPS` it runs (node
#: codes of :mod:`mtlfalsify.online.compiled_kernels`); the others (set atoms, ``H``/``O``/
#: ``S``) take the Python nodes.
KERNELS = {
    "const": _const,
    "predicate": _predicate,
    "not": _connective(NOT),
    "and": _connective(AND),
    "or": _connective(OR),
    "implies": _connective(IMPLIES),
    "iff": _connective(IFF),
    "always": _window,
    "eventually": _window,
    "until": _until,
    "prev": _shift(PREV),
    "next": _shift(NEXT),
}


def _plain(node: ast.Predicate, index: dict[str, int]) -> dict:
    """A plain predicate's operands and arithmetic, as :func:`~.nodes.plain_robustness`."""
    operands = (node.left, node.right)
    sigs = tuple(index[e.name] if isinstance(e, ast.Signal) else -1 for e in operands)
    numbers = tuple(0.0 if isinstance(e, ast.Signal) else float(e.value) for e in operands)
    if node.op in ("<", "<="):
        aux = RIGHT_MINUS_LEFT
    elif node.op in (">", ">="):
        zero = sigs[1] < 0 and numbers[1] == 0.0  # x - 0 is x (as offline)
        aux = LEFT if zero else LEFT_MINUS_RIGHT
    else:
        aux = MINUS_DISTANCE
    return {"kind": PLAIN, "aux": aux, "signals": sigs, "numbers": numbers}


def _derived(node: ast.Predicate | ast.Const, first_slot: int, atoms: list[_Atom]) -> dict:
    """An atom outside the plain form: a plain node of its derived slot, or of its constant.

    Args:
        node: The atom.
        first_slot: The first derived slot (after the signals').
        atoms: The arithmetic atoms so far; the new one is appended.

    Raises:
        _Unsupported: Arithmetic that :func:`~.scalar_expr.compile_predicate` does not
            compile, or a constant that offline rejects.
    """
    offline = Atom(node, 1, _common.single_use([node]))
    if not ast.signals_of(node):  # the same value at every sample, as offline broadcasts it
        try:
            value = float(offline.evaluate({}, np.zeros(1))[0, 0])
        except TraceError:
            raise _Unsupported from None
        return {"kind": PLAIN, "aux": LEFT, "numbers": (value, 0.0)}
    atom = _Atom(node, offline, batched=False)
    if atom.scalar is None:
        raise _Unsupported
    atoms.append(atom)
    return {"kind": PLAIN, "aux": LEFT, "signals": (first_slot + len(atoms) - 1, -1)}


class _Unsupported(Exception):
    """The formula is outside the compiled fragment."""
