"""Hypothesis strategies for the semantics tests: random traces and random resolved formulas.

Traces come in four timestamp kinds -- integer steps, decimal steps 0.1 and 0.04 (the cases
the 1e-9 endpoint tolerance exists for), and non-uniform steps -- batched or not, with values
drawn from a small integer grid (ties and zero robustness are frequent, which is where
boundary rules and Boolean-vs-robustness agreement are tested) or from floats.

Formulas (:data:`FORMULAS`) are trees and DAGs (:func:`dags`: shared sub-formulas, as
``let`` inlining makes them), and cover every operator: predicates with every comparison
over arithmetic expressions, true/false, not/and/or/implies/iff, the sample operators
rise/fall/prev/next (:data:`SAMPLE_OPS`; every engine runs them, the online monitor
included), G/F/H/O and U/S with intervals drawn in units of the sampling step (so
windows hit sample boundaries exactly, at decimal steps too) or as arbitrary decimals,
zero-width ``[a, a]``, beyond the trace, and unbounded. Strategies are
built once at import (hypothesis validates a strategy on first use, which is slow).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace

SIGNALS = ("x", "y")
STEP_KINDS = ("integer", "decimal-0.1", "decimal-0.04", "non-uniform")
_SETS_AVAILABLE = (Path(__file__).resolve().parents[2] / "mtlfalsify/semantics/sets.py").exists()


def _times(kind: str, n: int, draw: st.DrawFn) -> np.ndarray:
    if kind == "integer":
        return np.arange(n, dtype=np.float64) + draw(st.sampled_from([0.0, 3.0]))
    if kind == "decimal-0.1":
        return np.round(np.arange(n) * 0.1, 10) if draw(st.booleans()) else np.arange(n) * 0.1
    if kind == "decimal-0.04":
        return np.arange(n) * 0.04
    steps = draw(st.lists(st.sampled_from([0.1, 0.25, 0.5, 1.0, 1.5]), min_size=n, max_size=n))
    return np.cumsum(steps)


@st.composite
def traces(draw: st.DrawFn, *, max_samples: int = 36, batched: bool | None = None) -> Trace:
    """A trace over :data:`SIGNALS`, unbatched or batched (B in 1..3)."""
    n = draw(st.one_of(st.integers(1, 8), st.integers(16, max_samples)))  # 16+: uniform path
    kind = draw(st.sampled_from(STEP_KINDS))
    is_batched = draw(st.booleans()) if batched is None else batched
    shape = (draw(st.integers(1, 3)), n) if is_batched else (n,)
    size = int(np.prod(shape))
    if draw(st.booleans()):
        values = draw(st.lists(st.integers(-3, 3), min_size=size, max_size=size))
    else:
        floats = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
        values = draw(st.lists(floats, min_size=size, max_size=size))
    data = np.asarray(values, dtype=np.float64).reshape(shape)
    offset = draw(st.integers(0, size - 1))
    other = np.roll(data.reshape(-1), offset).reshape(shape)
    return Trace(_times(kind, n, draw), {"x": data, "y": other})


def sampling_unit(trace: Trace) -> float:
    """The unit in which drawn intervals are scaled: the step of a uniform trace, else 1."""
    if len(trace) < 2:
        return 1.0
    steps = np.diff(trace.times)
    return float(steps[0]) if np.ptp(steps) < 1e-9 else 1.0


_STEP_INTERVALS = st.builds(
    lambda lo, width: ast.Interval(float(lo), float(lo + width)),
    st.integers(0, 4),
    st.integers(0, 6),
)
_DECIMAL_INTERVALS = st.builds(
    lambda lo, width: ast.Interval(lo, round(lo + width, 2)),
    st.integers(0, 300).map(lambda v: v / 100),
    st.integers(0, 300).map(lambda v: v / 100),
)
_INTERVALS = st.one_of(
    _STEP_INTERVALS,
    _STEP_INTERVALS,
    _DECIMAL_INTERVALS,
    st.just(ast.Interval()),
    st.integers(0, 4).map(lambda lo: ast.Interval(float(lo), math.inf)),
)


def _expressions() -> st.SearchStrategy[ast.Expr]:
    leaves = st.one_of(
        st.sampled_from(SIGNALS).map(ast.Signal),
        st.integers(-2, 2).map(lambda v: ast.Num(float(v))),
    )

    def extend(inner: st.SearchStrategy[ast.Expr]) -> st.SearchStrategy[ast.Expr]:
        return st.one_of(
            inner.map(ast.Neg),
            st.builds(ast.BinOp, st.sampled_from(["+", "-", "*"]), inner, inner),
            st.builds(lambda e: ast.Call("abs", (e,)), inner),
            st.builds(
                lambda f, a, b: ast.Call(f, (a, b)), st.sampled_from(["min", "max"]), inner, inner
            ),
        )

    return st.recursive(leaves, extend, max_leaves=3)


def _atoms() -> st.SearchStrategy[ast.Formula]:
    signal = st.sampled_from(SIGNALS).map(ast.Signal)
    threshold = st.integers(-2, 2).map(lambda v: ast.Num(float(v)))
    simple = st.builds(ast.Predicate, st.sampled_from(ast.COMPARISONS), signal, threshold)
    arithmetic = st.builds(
        ast.Predicate, st.sampled_from(ast.COMPARISONS), _expressions(), _expressions()
    )
    options = [simple, simple, arithmetic, st.booleans().map(ast.Const)]
    if _SETS_AVAILABLE:
        options.append(_set_atoms())
    return st.one_of(*options)


def _set_atoms() -> st.SearchStrategy[ast.Formula]:
    regions = st.sampled_from(
        [
            ast.Box(lo=(-1.0, -math.inf), hi=(1.0, 2.0)),
            ast.HalfSpace(a=(1.0, -1.0), b=0.5),
            ast.Ball(center=(0.0, 1.0), radius=1.5),
        ]
    )
    args = (ast.Signal("x"), ast.Signal("y"))
    return st.builds(
        lambda region, negated: ast.InSet(args, "unsafe", region, negated), regions, st.booleans()
    )


#: The sample operators (rise/fall/prev/next), which every engine runs.
SAMPLE_OPS = (ast.Prev, ast.Next, ast.Rise, ast.Fall)


def _extend(inner: st.SearchStrategy[ast.Formula]) -> st.SearchStrategy[ast.Formula]:
    unary = [ast.Always, ast.Eventually, ast.Historically, ast.Once]
    binary = [ast.And, ast.Or, ast.Implies, ast.Iff]
    return st.one_of(
        inner.map(ast.Not),
        st.builds(lambda op, child: op(child), st.sampled_from(SAMPLE_OPS), inner),
        st.builds(lambda op, left, right: op(left, right), st.sampled_from(binary), inner, inner),
        # temporal operators weighted up: they are what the fast engine computes differently
        *[st.builds(lambda op, c, i: op(c, i), st.sampled_from(unary), inner, _INTERVALS)] * 2,
        *[st.builds(ast.Until, inner, inner, _INTERVALS)] * 2,
        *[st.builds(ast.Since, inner, inner, _INTERVALS)] * 2,
    )


#: Random resolved formulas over :data:`SIGNALS`, intervals in units of 1 (see :func:`scaled`).
TREES = st.recursive(_atoms(), _extend, max_leaves=5)


def _combine_any(draw: st.DrawFn, left: ast.Formula, right: ast.Formula) -> ast.Formula:
    """One operator of any kind over ``left`` (and ``right``): a DAG's next node."""
    kind = draw(st.sampled_from(["not", "binary", "unary", "unary", "until", "since", "sample"]))
    if kind == "not":
        return ast.Not(left)
    if kind == "sample":
        return draw(st.sampled_from(SAMPLE_OPS))(left)
    if kind == "binary":
        return draw(st.sampled_from([ast.And, ast.Or, ast.Implies, ast.Iff]))(left, right)
    if kind == "unary":
        op = draw(st.sampled_from([ast.Always, ast.Eventually, ast.Historically, ast.Once]))
        return op(left, draw(_INTERVALS))
    op = ast.Until if kind == "until" else ast.Since
    return op(left, right, draw(_INTERVALS))


@st.composite
def dags(draw: st.DrawFn, combine=_combine_any, atoms=None, max_steps: int = 6) -> ast.Formula:
    """A formula with shared sub-formulas, as ``let`` inlining makes them.

    A pool starts with a few atoms; each step applies an operator (``combine``) to members
    of the pool, any of them (so earlier nodes are read by several parents, and ``a & a``
    is frequent), and adds the result. The last one is the formula.
    """
    atoms = _atoms() if atoms is None else atoms
    pool = [draw(atoms) for _ in range(draw(st.integers(1, 3)))]
    for _ in range(draw(st.integers(1, max_steps))):
        pick = st.integers(0, len(pool) - 1)
        left, right = pool[draw(pick)], pool[draw(pick)]
        pool.append(combine(draw, left, right))
    return pool[-1]


#: Random DAGs (shared sub-formulas) over :data:`SIGNALS`, intervals in units of 1.
DAGS = dags()

#: Trees and DAGs: what the differential tests compare every engine on.
FORMULAS = st.one_of(TREES, DAGS)


def scaled(formula: ast.Formula, unit: float) -> ast.Formula:
    """Multiply every interval bound by ``unit`` (``k * 0.1`` as a user would write it).

    Memoised by node, so a DAG stays a DAG (each shared sub-formula is scaled once).
    """
    if unit == 1.0:
        return formula

    def combine(node, below):
        if not isinstance(node, ast.FORMULA_TYPES):
            return node
        fields, operands = {}, iter(below)
        for name in node.__dataclass_fields__:
            value = getattr(node, name)
            if isinstance(value, ast.Interval):
                value = ast.Interval(value.lo * unit, value.hi * unit)
            elif isinstance(value, ast.FORMULA_TYPES):
                value = next(operands)
            fields[name] = value
        return type(node)(**fields)

    def operands(node):
        if not isinstance(node, ast.FORMULA_TYPES):
            return ()
        return tuple(c for c in ast.children(node) if isinstance(c, ast.FORMULA_TYPES))

    return ast.fold(formula, operands, combine)


@st.composite
def traces_and_formulas(
    draw: st.DrawFn, *, max_samples: int = 36, batched: bool | None = None
) -> tuple[Trace, ast.Formula]:
    """A trace and a formula whose intervals are drawn in units of its sampling step."""
    trace = draw(traces(max_samples=max_samples, batched=batched))
    return trace, scaled(draw(FORMULAS), sampling_unit(trace))


def assert_same_signal(actual: np.ndarray, expected: np.ndarray, formula: ast.Formula) -> None:
    """Exact equality: both engines select among the same floats (set distances included,
    whose dot products are summed in a fixed order, so a batch and its rows agree bitwise).
    ``formula`` names the failing case in the assertion message."""
    np.testing.assert_array_equal(actual, expected, err_msg=f"formula: {formula}")
