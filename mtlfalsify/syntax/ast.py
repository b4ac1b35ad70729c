"""Abstract syntax of MTL formulas and the arithmetic expressions inside their predicates.

Nodes are frozen, slotted dataclasses: hashable (engines use them as keys to evaluate shared
sub-formulas once), cheap, and compared structurally. The ``span`` of a node (where it came
from in the source) is excluded from equality, so ``parse(print(f)) == f`` compares meaning.

Two layers:

* ``Expr``: real-valued arithmetic over signals -- :class:`Num`, :class:`Signal`,
  :class:`Neg`, :class:`BinOp`, :class:`Call`.
* ``Formula``: :class:`Const` (true/false), :class:`Predicate` (``e1 OP e2``),
  :class:`InSet` (set membership), Boolean connectives, and the future and past temporal
  operators, each with an :class:`Interval` ``[lo, hi]`` in the trace's time unit.

A *resolved* formula (what the engines evaluate) holds only these nodes: constants are folded
into :class:`Num`, ``let`` definitions are inlined, and every remaining name is a
:class:`Signal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Span:
    """A 1-based source position (line, column) and the end offset, for error messages."""

    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Num:
    """A numeric literal (or a folded named constant)."""

    value: float
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Signal:
    """A reference to a trace signal (column) by name."""

    name: str
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Neg:
    """Unary minus ``-e``."""

    operand: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


#: Binary arithmetic operators; ``^`` is exponentiation.
ARITH_OPS = ("+", "-", "*", "/", "^")


@dataclass(frozen=True, slots=True)
class BinOp:
    """Binary arithmetic ``left op right`` with ``op`` in :data:`ARITH_OPS`."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


#: Built-in functions and their arities.
FUNCTIONS = {"abs": 1, "sqrt": 1, "exp": 1, "min": 2, "max": 2}


@dataclass(frozen=True, slots=True)
class Call:
    """A built-in function call, ``func`` in :data:`FUNCTIONS`."""

    func: str
    args: tuple[Expr, ...]
    span: Span | None = field(default=None, compare=False, repr=False)


Expr = Num | Signal | Neg | BinOp | Call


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


@dataclass(frozen=True, slots=True)
class Const:
    """``true`` (robustness +inf) or ``false`` (robustness -inf)."""

    value: bool
    span: Span | None = field(default=None, compare=False, repr=False)


#: Comparison operators of predicates.
COMPARISONS = ("<", "<=", ">", ">=", "==")


@dataclass(frozen=True, slots=True)
class Predicate:
    """``left op right`` with ``op`` in :data:`COMPARISONS`."""

    op: str
    left: Expr
    right: Expr
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class InSet:
    """``(e1, ..., ek) in S`` (or ``not in`` when ``negated``); robustness is signed distance.

    ``set_name`` is kept for printing; ``region`` is the resolved convex set.
    """

    args: tuple[Expr, ...]
    set_name: str
    region: ConvexSet
    negated: bool = False
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Not:
    """Negation ``!phi``."""

    child: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class And:
    """Conjunction ``left & right``."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Or:
    """Disjunction ``left | right``."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Implies:
    """Implication ``left -> right`` (robustness of ``!left | right``)."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Iff:
    """Equivalence ``left <-> right`` (robustness of ``(left -> right) & (right -> left)``)."""

    left: Formula
    right: Formula
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Always:
    """``G[a,b] phi``: phi holds at every sample in the window."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Eventually:
    """``F[a,b] phi``: phi holds at some sample in the window."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Until:
    """``left U[a,b] right``."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Historically:
    """``H[a,b] phi``: the past dual of :class:`Always`."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Once:
    """``O[a,b] phi``: the past dual of :class:`Eventually`."""

    child: Formula
    interval: Interval = Interval()
    span: Span | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Since:
    """``left S[a,b] right``: the past dual of :class:`Until`."""

    left: Formula
    right: Formula
    interval: Interval = Interval()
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
)

EXPR_TYPES = (Num, Signal, Neg, BinOp, Call)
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
)
UNARY_TEMPORAL = (Always, Eventually, Historically, Once)
BINARY_TEMPORAL = (Until, Since)


def signals_of(node: Formula | Expr) -> frozenset[str]:
    """Return the names of every signal a resolved formula or expression reads."""
    if isinstance(node, Signal):
        return frozenset({node.name})
    names: set[str] = set()
    for child in children(node):
        names |= signals_of(child)
    return frozenset(names)


def children(node: Formula | Expr) -> tuple[Formula | Expr, ...]:
    """Return the direct sub-formulas / sub-expressions of a node, left to right."""
    if isinstance(node, (Num, Signal, Const)):
        return ()
    if isinstance(node, Neg):
        return (node.operand,)
    if isinstance(node, (BinOp, Predicate, And, Or, Implies, Iff, Until, Since)):
        return (node.left, node.right)
    if isinstance(node, Call):
        return node.args
    if isinstance(node, InSet):
        return node.args
    if isinstance(node, (Not, Always, Eventually, Historically, Once)):
        return (node.child,)
    raise TypeError(f"not an AST node: {node!r}")
