"""Build the node graph of an online monitor from a formula's plan, and its delay.

One node per plan node (:mod:`mtlfalsify.semantics.plan`: the distinct sub-formulas, a shared
one evaluated once), in the plan's evaluation order (children first). The plan has lowered
``!(a <= b)`` to the atom ``a > b`` exactly as for the offline engine
(:mod:`mtlfalsify.semantics.robustness`), so both produce the same floats, signed zeros
included.
"""

from __future__ import annotations

from mtlfalsify.online.nodes import Atom, Connective, Next, Node, Previous, Temporal
from mtlfalsify.semantics import _common
from mtlfalsify.semantics.plan import Plan, PlanNode, as_plan, kernels_for, lower
from mtlfalsify.syntax import ast


class _Build:
    def __init__(self, rows: int, truth: bool) -> None:
        self.rows, self.truth = rows, truth


def _atom(node: PlanNode, children: tuple[Node, ...], context: _Build) -> Node:
    return Atom(node.formula, context.rows, frozenset(), context.truth)


def _connective(node: PlanNode, children: tuple[Node, ...], context: _Build) -> Node:
    return Connective(node.kind, children, context.rows)


def _temporal(node: PlanNode, children: tuple[Node, ...], context: _Build) -> Node:
    past = node.op.temporal == "past"
    strict = node.until == "strict"  # (until/since; the plan has rewritten inclusive)
    return Temporal(node.op.reduce, past, node.interval, children, context.rows, strict)


def _previous(node: PlanNode, children: tuple[Node, ...], context: _Build) -> Node:
    return Previous(children, context.rows)


def _next(node: PlanNode, children: tuple[Node, ...], context: _Build) -> Node:
    return Next(children, context.rows)


#: The chunk node of every kind of :data:`mtlfalsify.semantics.plan.OPS`; ``rise``/``fall``
#: are ``prev`` (the plan lowers them).
KERNELS = {
    "const": _atom,
    "predicate": _atom,
    "inset": _atom,
    "not": _connective,
    "and": _connective,
    "or": _connective,
    "implies": _connective,
    "iff": _connective,
    "always": _temporal,
    "eventually": _temporal,
    "until": _temporal,
    "historically": _temporal,
    "once": _temporal,
    "since": _temporal,
    "prev": _previous,
    "next": _next,
}


def build_nodes(
    formula: ast.Formula | Plan, rows: int, until: str, truth: bool = False
) -> list[Node]:
    """Return the nodes of ``formula`` (or its plan) in evaluation order; the last is the root.

    ``truth``: atoms give the Boolean semantics (+1/-1) instead of robustness.

    Raises:
        UnsupportedKind: A kind without a chunk node (none: the tests check the table
            against the operator table).
    """
    plan = as_plan(formula, until)
    context = _Build(rows, truth)
    order: list[Node] = []
    for node, kernel in kernels_for(plan, KERNELS, "online chunk"):
        order.append(kernel(node, tuple(order[c] for c in node.children), context))
    atoms = [node for node in order if isinstance(node, Atom)]
    scratch = _common.single_use(
        [atom.formula for atom in atoms if not isinstance(atom.formula, ast.Const)]
    )
    for atom in atoms:
        atom.scratch = scratch
    return order


def future_horizon(formula: ast.Formula | Plan) -> float:
    """How far ahead (in time units) the robustness at a sample reads: the verdict delay.

    Predicates read the current sample (0); a future operator over ``[a, b]`` adds ``b`` to
    its operands' horizon; past operators and connectives take the largest of their operands'
    (:func:`mtlfalsify.semantics.plan.horizon_of`: ``next`` of an operand that reads only
    its own sample and the past is 0, any other ``next`` has no time bound). ``inf`` for an
    unbounded future operator. (The same for every until variant.)
    """
    return (formula if isinstance(formula, Plan) else lower(formula)).horizon
