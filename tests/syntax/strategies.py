"""Hypothesis strategies for *resolved* formulas: what parse_formula can return.

Resolved formulas have every constant subexpression folded, so an arithmetic node (Neg,
BinOp, Call) always has a non-constant operand, and negative numbers are Num leaves.
Every InSet draws its own region and a set name derived from it, so within one formula a
name never stands for two regions, as parse_formula(..., sets=...) requires.
"""

from __future__ import annotations

import math
import zlib

from hypothesis import strategies as st

from mtlfalsify.syntax import ast

#: Signal names, several of which start with or contain a keyword.
SIGNAL_NAMES = (
    "x",
    "y",
    "v_ego",
    "Gx",
    "F1",
    "notice",
    "Until_x",
    "inflow",
    "setpoint",
    "spectrum",
    "letter",
    "constant",
    "S_1",
    "O2",
    "H_",
    "true_x",
    "iff2",
    "_",
    "abs",
)
SET_NAMES = ("unsafe", "goal", "Gset", "in_zone")

numbers = st.floats(allow_nan=False)
finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e9, max_value=1e9)
signals = st.sampled_from(SIGNAL_NAMES).map(ast.Signal)


def _variable(expr: ast.Expr) -> ast.Expr:
    """``expr`` itself if it reads a signal, else a signal: folding leaves no constant node."""
    return ast.Signal("x") if isinstance(expr, ast.Num) else expr


def _binop(op: str, left: ast.Expr, right: ast.Expr) -> ast.BinOp:
    if isinstance(left, ast.Num) and isinstance(right, ast.Num):
        left = ast.Signal("y")
    return ast.BinOp(op, left, right)


def _extend_expressions(children: st.SearchStrategy[ast.Expr]) -> st.SearchStrategy[ast.Expr]:
    variables = children.map(_variable)
    return st.one_of(
        variables.map(ast.Neg),
        st.builds(_binop, st.sampled_from(ast.ARITH_OPS), children, children),
        st.builds(
            lambda func, arg: ast.Call(func, (arg,)),
            st.sampled_from(("abs", "sqrt", "exp")),
            variables,
        ),
        st.builds(
            lambda func, a, b: ast.Call(func, (_variable(a), b)),
            st.sampled_from(("min", "max")),
            children,
            children,
        ),
    )


expressions = st.recursive(
    st.one_of(signals, numbers.map(ast.Num)), _extend_expressions, max_leaves=6
)


@st.composite
def intervals(draw: st.DrawFn) -> ast.Interval:
    """[0, inf] (the default), a point, a bounded or an unbounded interval."""
    if draw(st.booleans()):
        return ast.Interval()
    lo = draw(st.floats(min_value=0, max_value=1e6, allow_nan=False))
    hi = draw(st.one_of(st.just(math.inf), st.floats(min_value=0, max_value=1e6)))
    return ast.Interval(lo, lo + hi)


def _vector(dim: int, elements: st.SearchStrategy[float]) -> st.SearchStrategy[tuple]:
    return st.lists(elements, min_size=dim, max_size=dim).map(tuple)


@st.composite
def boxes(draw: st.DrawFn, dim: int) -> ast.Box:
    lo, hi = [], []
    for _ in range(dim):
        low = draw(st.one_of(st.just(-math.inf), finite))
        high = draw(st.one_of(st.just(math.inf), st.floats(min_value=0, max_value=1e6)))
        lo.append(low)
        hi.append(high if math.isinf(low) else low + high)
    return ast.Box(tuple(lo), tuple(hi))


def _nonzero(dim: int, elements: st.SearchStrategy[float] = finite) -> st.SearchStrategy[tuple]:
    return _vector(dim, elements).map(lambda v: v if any(v) else (1.0, *v[1:]))


moderate = st.floats(min_value=-1e3, max_value=1e3)


@st.composite
def polytopes_around(draw: st.DrawFn, dim: int, rows: int) -> ast.Polytope:
    """A non-empty polytope: b = A x0 + slack for a drawn point x0 and slacks >= 0."""
    matrix = tuple(draw(_nonzero(dim, moderate)) for _ in range(rows))
    point = draw(_vector(dim, moderate))
    slack = draw(_vector(rows, st.floats(min_value=0, max_value=1e3)))
    b = tuple(
        sum(a * x for a, x in zip(row, point, strict=True)) + s
        for row, s in zip(matrix, slack, strict=True)
    )
    return ast.Polytope(matrix, b)


def regions(dim: int) -> st.SearchStrategy[ast.ConvexSet]:
    """Valid regions of one dimension, of all four kinds."""
    polytopes = st.integers(1, 4).flatmap(lambda rows: polytopes_around(dim, rows))
    balls = st.builds(ast.Ball, _vector(dim, finite), st.floats(min_value=0, max_value=1e6))
    return st.one_of(boxes(dim), st.builds(ast.HalfSpace, _nonzero(dim), finite), polytopes, balls)


def _named(base: str, region: ast.ConvexSet) -> str:
    """A set name unique to its region (a checksum of it), so one name never means two."""
    return f"{base}_{zlib.crc32(repr(region).encode()):08x}"


@st.composite
def memberships(draw: st.DrawFn) -> ast.InSet:
    """``(e1, ..., ek) in S`` with a random region S of dimension k."""
    dim = draw(st.integers(1, 3))
    region = draw(regions(dim))
    args = draw(st.lists(expressions, min_size=dim, max_size=dim))
    name = _named(draw(st.sampled_from(SET_NAMES)), region)
    return ast.InSet(tuple(args), name, region, draw(st.booleans()))


def _finite_side(expr: ast.Expr) -> ast.Expr:
    """A comparison with an infinite constant is an error (``x < inf``): use 0 instead."""
    return ast.Num(0.0) if isinstance(expr, ast.Num) and math.isinf(expr.value) else expr


def _predicate(op: str, left: ast.Expr, right: ast.Expr) -> ast.Predicate:
    return ast.Predicate(op, _finite_side(left), _finite_side(right))


def _extend_formulas(children: st.SearchStrategy[ast.Formula]) -> st.SearchStrategy[ast.Formula]:
    binary = st.sampled_from((ast.And, ast.Or, ast.Implies, ast.Iff))
    sample = st.sampled_from(tuple(ast.SAMPLE_OPERATORS.values()))
    return st.one_of(
        children.map(ast.Not),
        st.builds(lambda op, a: op(a), sample, children),
        st.builds(lambda op, a, b: op(a, b), binary, children, children),
        st.builds(
            lambda op, a, i: op(a, i), st.sampled_from(ast.WINDOW_OPERATORS), children, intervals()
        ),
        st.builds(
            lambda op, a, b, i: op(a, b, i),
            st.sampled_from(ast.UNTIL_OPERATORS),
            children,
            children,
            intervals(),
        ),
    )


#: Resolved formulas over every node type, sets and intervals included.
formulas = st.recursive(
    st.one_of(
        st.booleans().map(ast.Const),
        st.builds(_predicate, st.sampled_from(ast.COMPARISONS), expressions, expressions),
        memberships(),
    ),
    _extend_formulas,
    max_leaves=8,
)


def sets_of(node: ast.Formula | ast.Expr) -> dict[str, ast.ConvexSet]:
    """The regions a formula's InSet nodes use, by name (for parse_formula(sets=...))."""
    found = {node.set_name: node.region} if isinstance(node, ast.InSet) else {}
    for child in ast.children(node):
        found.update(sets_of(child))
    return found
