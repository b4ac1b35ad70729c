"""Abstract syntax of MTL formulas and the arithmetic expressions inside their predicates.

Nodes are frozen, slotted dataclasses: hashable (engines use them as keys to evaluate shared
sub-formulas once), cheap, and compared structurally. The ``span`` of a node (where it came
from in the source) is excluded from equality, so ``parse(print(f)) == f`` compares meaning.

Two layers:

* ``Expr``: real-valued arithmetic over signals -- :class:`Num`, :class:`Signal`,
  :class:`Neg`, :class:`BinOp`, :class:`Call` (and :class:`Param` in parametric formulas).
* ``Formula``: :class:`Const` (true/false), :class:`Predicate` (``e1 OP e2``),
  :class:`InSet` (set membership), Boolean connectives, and the future and past temporal
  operators, each with an :class:`Interval` ``[lo, hi]`` in the trace's time unit.

A *resolved* formula (what the engines evaluate) holds only these nodes: constants are folded
into :class:`Num`, ``let`` definitions are inlined, and every remaining name is a
:class:`Signal`. A *parametric* formula (a spec that uses a ``param``) also holds
:class:`Param` leaves and :class:`ParamInterval` bounds; engines see it only after
:func:`mtlfalsify.syntax.params.bind` has replaced them by numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, field
from typing import TypeVar


@dataclass(frozen=True, slots=True)
class Span:
    """A 1-based source position (line, column) and the end offset, for error messages."""

    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None


#: The deepest operator nesting a formula may have, after ``let`` inlining (docs/language.md):
#: deeper text is a located error; every pass handles this depth.
MAX_DEPTH = 500

# --------------------------------------------------------------------------- node identity


class DagNode:
    """Base of every syntax node: structural equality and hashing, both linear and iterative.

    Resolution inlines a ``let`` by reference, so a resolved formula is a DAG whose tree
    unfolding can be exponentially larger (``let a1 = a0 & a0`` ... ``let a30 = a29 & a29``).
    The dataclass-generated ``__hash__``/``__eq__`` would walk that tree recursively; here
    the hash is computed once per node from its children's cached hashes, the nesting
    ``depth`` is cached the same way, and ``==`` walks both DAGs with an explicit stack,
    visiting each pair of nodes once. Fields declared with ``compare=False`` (spans) are
    ignored, as in the dataclass default.
    """

    __slots__ = ("_depth", "_hash")

    def __post_init__(self) -> None:
        values = tuple(getattr(self, name) for name in _compared_fields(type(self)))
        depth = 0
        for value in values:
            for part in value if isinstance(value, tuple) else (value,):
                if isinstance(part, DagNode) and part._depth > depth:
                    depth = part._depth
        object.__setattr__(self, "_depth", depth + 1)
        object.__setattr__(self, "_hash", hash((type(self), values)))

    @property
    def depth(self) -> int:
        """The nesting depth: 1 for a leaf, 1 + the deepest child otherwise."""
        return self._depth

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if self is other:
            return True
        if type(other) is not type(self):
            return NotImplemented
        return _structurally_equal(self, other)

    def __reduce__(self) -> tuple:
        # rebuild through __init__ so that the cached hash is recomputed in the new process
        return type(self), tuple(getattr(self, f.name) for f in dataclasses.fields(self))


_COMPARED: dict[type, tuple[str, ...]] = {}


def _compared_fields(cls: type) -> tuple[str, ...]:
    """The names of the fields of a node class that take part in equality (not spans)."""
    names = _COMPARED.get(cls)
    if names is None:
        names = tuple(f.name for f in dataclasses.fields(cls) if f.compare)
        _COMPARED[cls] = names
    return names


def _structurally_equal(first: DagNode, second: DagNode) -> bool:
    """Compare two nodes field by field with an explicit stack (no recursion, no revisits)."""
    pending: list[tuple[object, object]] = [(first, second)]
    compared: set[tuple[int, int]] = set()
    while pending:
        a, b = pending.pop()
        if a is b:
            continue
        if isinstance(a, DagNode):
            if type(a) is not type(b) or a._hash != b._hash:  # type: ignore[union-attr]
                return False
            key = (id(a), id(b))
            if key not in compared:
                compared.add(key)
                pending.extend((getattr(a, n), getattr(b, n)) for n in _compared_fields(type(a)))
        elif isinstance(a, tuple):
            if not isinstance(b, tuple) or len(a) != len(b):
                return False
            pending.extend(zip(a, b, strict=True))
        elif a != b:
            return False
    return True


Result = TypeVar("Result")
Item = TypeVar("Item", bound=Hashable)


def fold(
    root: Item,
    children_of: Callable[[Item], Iterable[Item]],
    combine: Callable[[Item, list[Result]], Result],
    memo: dict[int, Result] | None = None,
) -> Result:
    """Evaluate ``combine`` bottom-up over a DAG, once per distinct node object, iteratively.

    Args:
        root: Where to start.
        children_of: The direct children of a node, in order.
        combine: Called as ``combine(node, [result of each child])`` after its children.
        memo: Results by ``id(node)``, kept across calls that share nodes (the caller keeps
            the nodes alive); a fresh one by default.

    Returns:
        ``combine``'s result for ``root``. Shared sub-DAGs are evaluated once (memoised on
        object identity), so the cost is linear in the number of distinct nodes, and the
        explicit stack puts no limit on the depth.
    """
    done: dict[int, Result] = {} if memo is None else memo
    alive: list[Item] = []
    pending: list[tuple[Item, list[Item] | None]] = [(root, None)]
    while pending:
        node, kids = pending.pop()
        if kids is not None:
            done[id(node)] = combine(node, [done[id(kid)] for kid in kids])
            continue
        if id(node) in done:
            continue
        kids = list(children_of(node))
        alive.append(node)  # ids stay unique only while the objects live
        pending.append((node, kids))
        pending.extend((kid, None) for kid in reversed(kids) if id(kid) not in done)
    return done[id(root)]


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True, eq=False)
class Num(DagNode):
    """A numeric literal (or a folded named constant)."""

    value: float
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Signal(DagNode):
    """A reference to a trace signal (column) by name."""

    name: str
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Neg(DagNode):
    """Unary minus ``-e``."""

    operand: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


#: Binary arithmetic operators; ``^`` is exponentiation.
ARITH_OPS = ("+", "-", "*", "/", "^")


@dataclass(frozen=True, slots=True, eq=False)
class BinOp(DagNode):
    """Binary arithmetic ``left op right`` with ``op`` in :data:`ARITH_OPS`."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


#: Built-in functions and their arities.
FUNCTIONS = {"abs": 1, "sqrt": 1, "exp": 1, "min": 2, "max": 2}


@dataclass(frozen=True, slots=True, eq=False)
class Call(DagNode):
    """A built-in function call, ``func`` in :data:`FUNCTIONS`."""

    func: str
    args: tuple[Expr, ...]
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Param(DagNode):
    """A parameter declared ``param NAME in [lo, hi]``: a number that mining chooses.

    A formula that holds a :class:`Param` is *parametric*: no engine evaluates it until
    every parameter is bound to a number (:func:`mtlfalsify.syntax.params.bind`), and
    ``mtlfalsify mine`` searches ``[lo, hi]`` for the tightest value (docs/mining.md).
    ``span`` is where the parameter is used, ``decl_span`` where it is declared; neither
    takes part in equality.
    """

    name: str
    lo: float
    hi: float
    span: Span | None = field(default=None, compare=False, repr=False)
    decl_span: Span | None = field(default=None, compare=False, repr=False)


Expr = Num | Signal | Neg | BinOp | Call | Param


# --------------------------------------------------------------------------- intervals


@dataclass(frozen=True, slots=True)
class Interval:
    """A closed time interval ``[lo, hi]`` with ``0 <= lo <= hi``; ``hi`` may be ``inf``."""

    lo: float = 0.0
    hi: float = math.inf
    span: Span | None = field(default=None, compare=False, repr=False)

    @property
    def is_unbounded(self) -> bool:
        """True when the interval is ``[0, inf]`` (the default when none is written)."""
        return self.lo == 0.0 and math.isinf(self.hi)


@dataclass(frozen=True, slots=True, eq=False)
class ParamInterval(DagNode):
    """A time interval whose bounds are number expressions over parameters: ``[0, p]``.

    It stands in the ``interval`` field of a temporal operator of a parametric formula only;
    binding the parameters turns it into an :class:`Interval`. A bound without a parameter
    is a :class:`Num`.
    """

    lo: Expr
    hi: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


# --------------------------------------------------------------------------- sets


@dataclass(frozen=True, slots=True)
class Box:
    """Axis-aligned box ``{x : lo <= x <= hi}`` (entries may be +-inf)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class HalfSpace:
    """Half-space ``{x : a . x <= b}``."""

    a: tuple[float, ...]
    b: float


@dataclass(frozen=True, slots=True)
class Polytope:
    """Polytope ``{x : A x <= b}`` (rows of ``A`` paired with entries of ``b``)."""

    A: tuple[tuple[float, ...], ...]  # the conventional name of the matrix
    b: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Ball:
    """Euclidean ball ``{x : ||x - center|| <= radius}``."""

    center: tuple[float, ...]
    radius: float


ConvexSet = Box | HalfSpace | Polytope | Ball


# --------------------------------------------------------------------------- formulas


@dataclass(frozen=True, slots=True, eq=False)
class Const(DagNode):
    """``true`` (robustness +inf) or ``false`` (robustness -inf)."""

    value: bool
    span: Span | None = field(default=None, compare=False, repr=False)


#: Comparison operators of predicates.
COMPARISONS = ("<", "<=", ">", ">=", "==")


@dataclass(frozen=True, slots=True, eq=False)
class Predicate(DagNode):
    """``left op right`` with ``op`` in :data:`COMPARISONS`."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class InSet(DagNode):
    """``(e1, ..., ek) in S`` (or ``not in`` when ``negated``); robustness is signed distance.

    ``set_name`` is kept for printing; ``region`` is the resolved convex set.
    """

    args: tuple[Expr, ...]
    set_name: str
    region: ConvexSet
    negated: bool = False
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Not(DagNode):
    """Negation ``!phi``."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class And(DagNode):
    """Conjunction ``left & right``."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Or(DagNode):
    """Disjunction ``left | right``."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Implies(DagNode):
    """Implication ``left -> right`` (robustness of ``!left | right``)."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Iff(DagNode):
    """Equivalence ``left <-> right`` (robustness of ``(left -> right) & (right -> left)``)."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Always(DagNode):
    """``G[a,b] phi``: phi holds at every sample in the window.

    The ``interval`` of a temporal operator is a :class:`ParamInterval` in a parametric
    formula (one that no engine evaluates before its parameters are bound).
    """

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Eventually(DagNode):
    """``F[a,b] phi``: phi holds at some sample in the window."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Until(DagNode):
    """``left U[a,b] right``."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Historically(DagNode):
    """``H[a,b] phi``: the past dual of :class:`Always`."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Once(DagNode):
    """``O[a,b] phi``: the past dual of :class:`Eventually`."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Since(DagNode):
    """``left S[a,b] right``: the past dual of :class:`Until`."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Prev(DagNode):
    """``prev(phi)``: phi at the previous sample (``+inf``, true, at the first sample)."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Next(DagNode):
    """``next(phi)``: phi at the next sample (``+inf``, true, at the last sample)."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Rise(DagNode):
    """``rise(phi)``: ``phi & prev(!phi)`` (phi itself at the first sample)."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Fall(DagNode):
    """``fall(phi)``: ``!phi & prev(phi)`` (``!phi`` at the first sample)."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


Formula = (
    Const
    | Predicate
    | InSet
    | Not
    | And
    | Or
    | Implies
    | Iff
    | Always
    | Eventually
    | Until
    | Historically
    | Once
    | Since
    | Prev
    | Next
    | Rise
    | Fall
)

EXPR_TYPES = (Num, Signal, Neg, BinOp, Call, Param)
FORMULA_TYPES = (
    Const,
    Predicate,
    InSet,
    Not,
    And,
    Or,
    Implies,
    Iff,
    Always,
    Eventually,
    Until,
    Historically,
    Once,
    Since,
    Prev,
    Next,
    Rise,
    Fall,
)
#: The window operators: one operand, an interval, a min (G, H) or max (F, O) over the window.
WINDOW_OPERATORS: tuple[type, ...] = (Always, Eventually, Historically, Once)
#: The until/since operators: two operands and an interval.
UNTIL_OPERATORS: tuple[type, ...] = (Until, Since)
#: Every temporal operator: the window and until/since operators and the sample operators
#: (``prev``/``next``/``rise``/``fall`` read another sample). A formula without any is a state
#: formula: its value at a sample depends on that sample only.
TEMPORAL_OPERATORS: tuple[type, ...] = (
    *WINDOW_OPERATORS,
    *UNTIL_OPERATORS,
    Prev,
    Next,
    Rise,
    Fall,
)
#: The sample operators (one operand, no interval; written as calls): name -> node type.
SAMPLE_OPERATORS: dict[str, type] = {"rise": Rise, "fall": Fall, "prev": Prev, "next": Next}


def signals_of(node: Formula | Expr) -> frozenset[str]:
    """Return the names of every signal a resolved formula or expression reads.

    Linear in the number of distinct nodes (a ``let`` used twice is visited once).
    """

    def combine(current: Formula | Expr, below: list[frozenset[str]]) -> frozenset[str]:
        if isinstance(current, Signal):
            return frozenset({current.name})
        return frozenset().union(*below)

    return fold(node, children, combine)


def children(node: Formula | Expr) -> tuple[Formula | Expr, ...]:
    """Return the direct sub-formulas / sub-expressions of a node, left to right."""
    if isinstance(node, (Num, Signal, Const, Param)):
        return ()
    if isinstance(node, ParamInterval):
        return (node.lo, node.hi)
    if isinstance(node, Neg):
        return (node.operand,)
    if isinstance(node, (BinOp, Predicate, And, Or, Implies, Iff, Until, Since)):
        return (node.left, node.right)
    if isinstance(node, Call):
        return node.args
    if isinstance(node, InSet):
        return node.args
    if isinstance(node, (Not, Always, Eventually, Historically, Once, Prev, Next, Rise, Fall)):
        return (node.child,)
    raise TypeError(f"not an AST node: {node!r}")
