r"""One lowering for every robustness engine: a resolved formula DAG -> a flat :class:`Plan`.

A resolved formula is a DAG (``let`` inlining shares nodes), whose tree can be exponentially
larger (``let a1 = a0 & a0`` ... ``let a60 = a59 & a59``: 61 distinct nodes, 2^61 tree nodes).
:func:`lower` walks it once, iteratively and memoised on structural equality (the cached
hashes of :class:`~mtlfalsify.syntax.ast.DagNode`), and returns the distinct sub-formulas in
topological order (operands first, left to right), each a :class:`PlanNode`: its *kind* (a key
of :data:`OPS`), the indices of its operands, its interval and window constants, its future
horizon and whether it reads the past. The rewrites every engine shares are done here, once:

* ``rise(phi)`` is ``phi & prev(!phi)`` and ``fall(phi)`` is ``!phi & prev(phi)`` (their
  definitions): the kinds are ``prev`` and ``next``, no engine has a rise/fall kernel, and
  :attr:`Plan.index` maps the ``rise``/``fall`` node to its definition's.
* ``!(a < b)`` is the atom ``a >= b`` (and so on for ``<=``, ``>``, ``>=``): ``-(b - a)`` is
  ``a - b`` bit for bit, the Boolean values are complementary, and ``!(gap <= 0)`` becomes
  ``gap > 0``, i.e. the signal itself. :attr:`Plan.fused` remembers each such predicate, so
  a diagnostic can still give its own signal (the negation of the plan node's).
* The inclusive until/since (``phi`` must hold at the witness too) is the non-strict one
  with ``psi' = psi & phi``: ``max_j min(psi_j, min_{i <= k <= j} phi_k) = max_j
  min(min(psi_j, phi_j), min_{i <= k < j} phi_k)``, the same floats (min only). So
  :func:`lower` takes the variant, every ``until``/``since`` node carries its own
  (:attr:`PlanNode.until`: ``"strict"`` or ``"non-strict"``, never ``"inclusive"``), and no
  engine has an inclusive kernel.

Every engine except the reference oracle (which stays on the formula: an oracle must not share
the code it judges) is a table ``{kind: kernel}`` over the plan: the numpy engine
(:mod:`mtlfalsify.semantics.robustness`), the online chunk nodes
(:mod:`mtlfalsify.online.compile`), the per-sample nodes (:mod:`mtlfalsify.online.fast`), the
compiled path (:mod:`mtlfalsify.online.compiled`) and torch (:mod:`mtlfalsify.torch.monitor`).
:func:`kernels_for` checks a table against the plan at build time: a kind without a kernel is
an :class:`UnsupportedKind` naming the engine and the operator, never another operator's value.

:data:`OPS` says what each kind is: its arity, its identity (the value of an empty window),
its polarity in each operand (+1: non-decreasing, -1: non-increasing, 0: neither), whether it
looks into the future or the past, and its window reduction; :func:`horizon_of` is the horizon
rule (a future operator over ``[a, b]`` adds ``b``).

>>> from mtlfalsify import parse
>>> lets = "".join(f"let a{i} = a{i - 1} & a{i - 1}\n" for i in range(1, 61))
>>> plan = lower(parse(f"let a0 = x > 0\n{lets}spec s = G[0, 2] !(a60 -> x <= 1)").formula)
>>> len(plan), plan.horizon, [node.kind for node in plan.nodes[-4:]]
(65, 2.0, ['predicate', 'implies', 'not', 'always'])
>>> inclusive = lower(parse("spec s = (x > 0) U[0, 1] (y > 0)").formula, "inclusive")
>>> [(node.kind, node.children, node.until) for node in inclusive.nodes[2:]]
[('and', (1, 0), None), ('until', (0, 2), 'non-strict')]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TypeVar

from mtlfalsify.semantics import _common
from mtlfalsify.syntax import ast

__all__ = [
    "FLIPPED",
    "OPS",
    "SUGAR",
    "Op",
    "Plan",
    "PlanNode",
    "UnsupportedKind",
    "as_plan",
    "horizon_of",
    "kernels_for",
    "kind_of",
    "lower",
]

INF = math.inf


@dataclass(frozen=True, slots=True)
class Op:
    """What a kind of plan node is, for every engine.

    Attributes:
        kind: The name (a key of :data:`OPS`).
        node_type: The AST class it comes from.
        arity: How many sub-formula operands it has (atoms: 0).
        identity: The value over an empty window / of an empty aggregate, or None.
        polarity: Per operand: +1 non-decreasing, -1 non-increasing, 0 neither.
        temporal: ``"future"``, ``"past"`` or None (atoms and connectives).
        reduce: The window reduction of a temporal operator: ``"min"``, ``"max"``,
            ``"until"`` (clamp compositions) or ``"shift"`` (``prev``/``next``: the operand
            one sample back/ahead, the identity where there is none), None otherwise.
    """

    kind: str
    node_type: type
    arity: int
    identity: float | None
    polarity: tuple[int, ...]
    temporal: str | None = None
    reduce: str | None = None


#: The operator table: kind -> :class:`Op`, in the order of :data:`ast.FORMULA_TYPES`.
OPS: dict[str, Op] = {
    op.kind: op
    for op in (
        Op("const", ast.Const, 0, None, ()),
        Op("predicate", ast.Predicate, 0, None, ()),
        Op("inset", ast.InSet, 0, None, ()),
        Op("not", ast.Not, 1, None, (-1,)),
        Op("and", ast.And, 2, INF, (1, 1)),
        Op("or", ast.Or, 2, -INF, (1, 1)),
        Op("implies", ast.Implies, 2, None, (-1, 1)),
        Op("iff", ast.Iff, 2, None, (0, 0)),
        Op("always", ast.Always, 1, INF, (1,), "future", "min"),
        Op("eventually", ast.Eventually, 1, -INF, (1,), "future", "max"),
        Op("until", ast.Until, 2, -INF, (1, 1), "future", "until"),
        Op("historically", ast.Historically, 1, INF, (1,), "past", "min"),
        Op("once", ast.Once, 1, -INF, (1,), "past", "max"),
        Op("since", ast.Since, 2, -INF, (1, 1), "past", "until"),
        Op("prev", ast.Prev, 1, INF, (1,), "past", "shift"),
        Op("next", ast.Next, 1, INF, (1,), "future", "shift"),
    )
}

#: The formula types :func:`lower` rewrites to their definitions (no kind of their own).
SUGAR: tuple[type, ...] = (ast.Rise, ast.Fall)

_KIND_OF_TYPE: dict[type, str] = {op.node_type: op.kind for op in OPS.values()}

#: The comparison whose robustness is the negation of the key's: ``!(a < b)`` is ``a >= b``.
FLIPPED = {"<": ">=", "<=": ">", ">": "<=", ">=": "<"}


def kind_of(node: ast.Formula) -> str:
    """The kind (a key of :data:`OPS`) of a resolved formula node.

    Raises:
        TypeError: For anything else (an expression, a parametric node, another object).
    """
    kind = _KIND_OF_TYPE.get(type(node))
    if kind is None:
        raise TypeError(f"not a resolved formula node: {node!r}")
    return kind


def horizon_of(
    kind: str, interval: ast.Interval | None, operands: list[float], reads_future: bool = False
) -> float:
    """The horizon rule: h such that the value at sample i is final once a sample later.

    Later, that is, than ``t_i + h`` (or once the stream has ended). Atoms read the current
    sample (0); a future operator over ``[a, b]`` adds ``b`` to its operands' largest
    horizon; past operators and connectives take the largest. ``next`` reads sample i + 1,
    the first sample later than ``t_i``: horizon 0 when its operand is final as soon as its
    own sample arrives (no future operator, ``next`` included, at or below it:
    ``reads_future`` False). Otherwise (``next(next(p))``, ``next(G[0, 0] p)``, ``next(F[0,
    2] p)``) the value waits for a sample after sample i + 1, whose time is unknown until it
    arrives: no time bound, ``inf``. A window over a horizon-0 ``next`` keeps its bound: the
    last sample j of ``[t_i + a, t_i + b]`` reads j + 1, the sample past the window whose
    arrival the window waits for anyway.
    """
    inner = max(operands, default=0.0)
    if kind == "next":
        return INF if reads_future else 0.0
    if OPS[kind].temporal == "future":
        assert interval is not None
        inner = inner + interval.hi
    return inner


@dataclass(frozen=True, slots=True, eq=False)
class PlanNode:
    """One distinct sub-formula of a plan.

    Attributes:
        kind: The key of :data:`OPS`.
        children: The indices (in the plan) of its operands, in order.
        formula: The sub-formula it computes (for a fused ``!(a <= b)``: the atom ``a > b``).
        interval: A temporal operator's interval, else None.
        window: A temporal operator's window constants (:func:`_common.window_constants`).
        horizon: Its future horizon (:func:`horizon_of`; ``inf`` when unbounded).
        reads_past: Whether it or an operand below it is a past operator.
        reads_future: Whether it or an operand below it is a future operator (``next``
            included): if not, its value at a sample is final when that sample arrives.
        until: An ``until``/``since`` node's variant, ``"strict"`` or ``"non-strict"`` (the
            plan has rewritten the inclusive one), else None.
    """

    kind: str
    children: tuple[int, ...]
    formula: ast.Formula
    interval: ast.Interval | None = None
    window: tuple[float, float] | None = None
    horizon: float = 0.0
    reads_past: bool = False
    reads_future: bool = False
    until: str | None = None

    @property
    def op(self) -> Op:
        """Its entry of the operator table."""
        return OPS[self.kind]


@dataclass(frozen=True, eq=False)
class Plan:
    """The distinct sub-formulas of a formula in topological order; the last is the root.

    Attributes:
        formula: The formula it lowers.
        nodes: The plan nodes, operands before their operators.
        index: Every sub-formula (structurally; ``!(a <= b)`` and ``a > b`` alike) -> its node.
        fused: Each predicate whose negation was fused -> that negation (``a <= b`` ->
            ``!(a <= b)``): its own signal is the negation of the fused node's.
        signals: The names of the signals the formula reads.
        until: The until/since variant it was lowered for (one of ``UNTIL_VARIANTS``).
    """

    formula: ast.Formula
    nodes: tuple[PlanNode, ...]
    index: Mapping[ast.Formula, int] = field(repr=False)
    fused: Mapping[ast.Predicate, ast.Not] = field(repr=False)
    signals: frozenset[str] = frozenset()
    until: str = "strict"

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def root(self) -> PlanNode:
        """The node of the whole formula."""
        return self.nodes[-1]

    @property
    def horizon(self) -> float:
        """The formula's future horizon (the online verdict delay)."""
        return self.root.horizon

    @property
    def reads_past(self) -> bool:
        """Whether the formula has a past operator (H, O, S, prev; rise and fall)."""
        return self.root.reads_past

    def kinds(self) -> frozenset[str]:
        """The kinds the plan uses."""
        return frozenset(node.kind for node in self.nodes)


def _operands(node: ast.Formula, until: str) -> tuple[ast.Formula, ...]:
    """The sub-formulas a plan node of ``node`` reads (none for atoms and fused negations).

    An inclusive ``phi U psi`` / ``phi S psi`` reads ``(phi, psi & phi)`` (module docstring).
    """
    if isinstance(node, (ast.Const, ast.Predicate, ast.InSet)) or _fused(node) is not None:
        return ()
    if until == "inclusive" and type(node) in (ast.Until, ast.Since):
        return node.left, ast.And(node.right, node.left, node.span)  # type: ignore[union-attr]
    return tuple(ast.children(node))


def _fused(node: ast.Formula) -> ast.Predicate | None:
    """The atom ``a > b`` that ``!(a <= b)`` lowers to (None for any other node)."""
    if type(node) is ast.Not:
        child = node.child
        if type(child) is ast.Predicate and child.op in FLIPPED:
            return ast.Predicate(FLIPPED[child.op], child.left, child.right, span=child.span)
    return None


def _desugared(node: ast.Formula) -> ast.Formula | None:
    """``rise(phi)`` as ``phi & prev(!phi)``, ``fall(phi)`` as ``!phi & prev(phi)``; else None.

    rtamt's definitions (``min(rho_i, -rho_{i-1})``, ``min(-rho_i, rho_{i-1})``, with the
    weak ``prev``'s ``+inf`` before the first sample), so every engine runs them through
    its ``prev`` kernel: the same floats (negation is exact, min commutes).
    """
    if type(node) is ast.Rise:
        phi = node.child
        return ast.And(phi, ast.Prev(ast.Not(phi, span=node.span), span=node.span), node.span)
    if type(node) is ast.Fall:
        phi = node.child
        return ast.And(ast.Not(phi, span=node.span), ast.Prev(phi, span=node.span), node.span)
    return None


def lower(formula: ast.Formula, until: str = "strict") -> Plan:
    """Lower a resolved formula to its :class:`Plan` for the until/since variant ``until``.

    Linear in the number of distinct sub-formulas (each is lowered once, keyed structurally,
    so equal sub-formulas built separately share a node too), with an explicit stack (no
    limit on the depth).

    Raises:
        ConfigError: For an unknown ``until`` variant.
        TypeError: For a node that is not a resolved formula node (e.g. an unbound parameter
            interval).
    """
    until = _common.check_until_variant(until)
    variant = "non-strict" if until == "inclusive" else until
    nodes: list[PlanNode] = []
    index: dict[ast.Formula, int] = {}
    fused: dict[ast.Predicate, ast.Not] = {}
    pending: list[tuple[ast.Formula, bool]] = [(formula, False)]
    while pending:
        node, operands_done = pending.pop()
        if node in index:
            continue
        sugar = _desugared(node)
        if sugar is not None:  # rise / fall: the node of their definition
            if sugar in index:
                index[node] = index[sugar]
            else:
                pending.append((node, False))
                pending.append((sugar, False))
            continue
        atom = _fused(node)
        if atom is not None:  # !(a <= b): the node of a > b
            if atom in index:
                index[node] = index[atom]
                fused[node.child] = node  # type: ignore[union-attr]
            else:
                pending.append((node, False))
                pending.append((atom, False))
            continue
        if not operands_done:
            pending.append((node, True))
            pending.extend((operand, False) for operand in reversed(_operands(node, until)))
            continue
        kind = kind_of(node)
        children = tuple(index[operand] for operand in _operands(node, until))
        below = [nodes[c] for c in children]
        interval = getattr(node, "interval", None) if OPS[kind].temporal else None
        if interval is not None and not isinstance(interval, ast.Interval):
            raise TypeError(f"not a resolved interval (bind the parameters first): {interval!r}")
        made = PlanNode(
            kind=kind,
            children=children,
            formula=node,
            interval=interval,
            window=None if interval is None else _common.window_constants(interval),
            horizon=horizon_of(
                kind, interval, [b.horizon for b in below], any(b.reads_future for b in below)
            ),
            reads_past=OPS[kind].temporal == "past" or any(b.reads_past for b in below),
            reads_future=OPS[kind].temporal == "future" or any(b.reads_future for b in below),
            until=variant if OPS[kind].reduce == "until" else None,
        )
        index[node] = len(nodes)
        nodes.append(made)
    return Plan(formula, tuple(nodes), index, fused, ast.signals_of(formula), until)


def as_plan(source: ast.Formula | Plan, until: str) -> Plan:
    """``source`` itself if it is a plan lowered for ``until``, else its lowering.

    Raises:
        ValueError: For a plan lowered for another variant (a caller's mix-up, not input).
    """
    if not isinstance(source, Plan):
        return lower(source, until)
    if source.until != until:
        raise ValueError(f"a plan lowered for until={source.until!r}, used for {until!r}")
    return source


class UnsupportedKind(TypeError):
    """An engine has no kernel for a kind of the plan (it refuses at build time)."""

    def __init__(self, engine: str, kind: str) -> None:
        super().__init__(f"the {engine} engine has no kernel for the operator '{kind}'")
        self.engine = engine
        self.kind = kind


Kernel = TypeVar("Kernel")


def kernels_for(
    plan: Plan, table: Mapping[str, Kernel], engine: str
) -> list[tuple[PlanNode, Kernel]]:
    """Each node of ``plan`` with its engine's kernel, checked before anything is built.

    Raises:
        UnsupportedKind: For the first kind of the plan that ``table`` lacks.
    """
    for kind in sorted(plan.kinds() - table.keys()):
        raise UnsupportedKind(engine, kind)
    return [(node, table[node.kind]) for node in plan.nodes]
