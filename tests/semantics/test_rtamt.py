"""Cross-check against rtamt's discrete-time offline monitor on the fragment where we agree.

rtamt's until/since is our ``until="non-strict"`` (phi from the current sample, psi at the
witness), its bounds count samples of its sampling period, and its windows running past the
trace end behave as our truncation (it pads with +inf for always, -inf for eventually and
for the witness of until, and the past operators pad the trace start the same way). Outside
the fragment, by design: rtamt's ``iff`` is ``-|l - r|`` (ours is the conjunction of both
implications, as the issue defines), it has no ``true``/``false`` robustness, and it rejects
bounds that are not multiples of the sampling period. So the fragment is: predicates,
not/and/or/implies, prev/next/rise/fall, and G/F/U/H/O/S with integer bounds (in samples)
or unbounded, on traces sampled at t = 0, 1, 2, ...

``prev``/``next`` are rtamt's weak ones (``+inf`` where the sample does not exist; rtamt's
strong variants, ``-inf`` there, we do not have: ``!prev(!phi)`` is one), and ``rise``/
``fall`` its definitions (``phi & prev(!phi)``, ``!phi & prev(phi)``), so the fragment
agrees bit for bit. Outside it: on a trace with irregular sampling ours still step one
*sample* (rtamt's discrete time has one period), and our online monitor runs ``next``
(rtamt's online monitors have none).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtlfalsify.semantics.robustness import compile_formula
from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace

rtamt = pytest.importorskip("rtamt")

_UNARY = {
    ast.Always: "always",
    ast.Eventually: "eventually",
    ast.Historically: "historically",
    ast.Once: "once",
}
_BINARY = {ast.And: "and", ast.Or: "or", ast.Implies: "implies"}
#: rtamt's (weak) prev/next and its rise/fall: ours by the same definitions (docs/language.md)
_SAMPLE = {ast.Prev: "prev", ast.Next: "next", ast.Rise: "rise", ast.Fall: "fall"}


def to_rtamt(node: ast.Formula) -> str:
    """Our AST in rtamt's STL syntax."""
    if isinstance(node, ast.Predicate):
        return f"({node.left.name} {node.op} {node.right.value!r})"
    if isinstance(node, ast.Not):
        return f"(not {to_rtamt(node.child)})"
    if isinstance(node, tuple(_BINARY)):
        return f"({to_rtamt(node.left)} {_BINARY[type(node)]} {to_rtamt(node.right)})"
    if isinstance(node, tuple(_SAMPLE)):
        return f"({_SAMPLE[type(node)]}({to_rtamt(node.child)}))"
    bounds = "" if node.interval.is_unbounded else f"[{node.interval.lo:g},{node.interval.hi:g}]"
    if isinstance(node, tuple(_UNARY)):
        return f"({_UNARY[type(node)]}{bounds}({to_rtamt(node.child)}))"
    word = "until" if isinstance(node, ast.Until) else "since"
    return f"({to_rtamt(node.left)} {word}{bounds} {to_rtamt(node.right)})"


def rtamt_robustness(formula: ast.Formula, trace: Trace) -> np.ndarray:
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in trace.names:
        spec.declare_var(name, "float")
    spec.spec = to_rtamt(formula)
    spec.parse()
    data = {"time": [int(t) for t in trace.times]}
    data.update({name: [float(v) for v in trace[name]] for name in trace.names})
    return np.array([value for _, value in spec.evaluate(data)], dtype=np.float64)


_INTERVALS = st.one_of(
    st.builds(
        lambda lo, width: ast.Interval(float(lo), float(lo + width)),
        st.integers(0, 3),
        st.integers(0, 3),
    ),
    st.just(ast.Interval()),
)
_ATOMS = st.builds(
    ast.Predicate,
    st.sampled_from(["<", "<=", ">", ">=", "=="]),
    st.sampled_from(["x", "y"]).map(ast.Signal),
    st.integers(-2, 2).map(lambda v: ast.Num(float(v))),
)


def _extend(inner):
    return st.one_of(
        inner.map(ast.Not),
        st.builds(
            lambda op, a, b: op(a, b), st.sampled_from(sorted(_BINARY, key=str)), inner, inner
        ),
        st.builds(
            lambda op, a, i: op(a, i), st.sampled_from(sorted(_UNARY, key=str)), inner, _INTERVALS
        ),
        st.builds(ast.Until, inner, inner, _INTERVALS),
        st.builds(ast.Since, inner, inner, _INTERVALS),
        st.builds(lambda op, a: op(a), st.sampled_from(sorted(_SAMPLE, key=str)), inner),
    )


FRAGMENT = st.recursive(_ATOMS, _extend, max_leaves=4)


@st.composite
def integer_traces(draw):
    n = draw(st.integers(2, 14))  # rtamt raises UnboundLocalError on a one-sample trace
    values = st.lists(st.integers(-3, 3).map(float), min_size=n, max_size=n)
    return Trace(np.arange(n, dtype=float), {"x": draw(values), "y": draw(values)})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formula=FRAGMENT, trace=integer_traces())
def test_non_strict_until_matches_rtamt_discrete_time(formula, trace):
    ours = compile_formula(formula, until="non-strict").robustness_signal(trace)
    np.testing.assert_array_equal(ours, rtamt_robustness(formula, trace))


def test_worked_until_example_matches_rtamt_only_in_the_non_strict_variant():
    trace = Trace([0, 1, 2, 3], {"x": [3.0, 4.0, 1.0, 6.0], "y": [-3.0, -2.0, 5.0, 0.0]})
    x = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
    y = ast.Predicate(">", ast.Signal("y"), ast.Num(0.0))
    formula = ast.Until(x, y, ast.Interval(0.0, 3.0))
    theirs = rtamt_robustness(formula, trace)
    np.testing.assert_array_equal(theirs, [3.0, 4.0, 5.0, 0.0])
    np.testing.assert_array_equal(
        compile_formula(formula, until="non-strict").robustness_signal(trace), theirs
    )
    assert not np.array_equal(compile_formula(formula).robustness_signal(trace), theirs)


def test_rtamt_iff_differs_by_definition():
    trace = Trace([0, 1], {"x": [1.0, -2.0], "y": [3.0, -1.0]})
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.spec = "(x > 0) iff (y > 0)"
    spec.parse()
    theirs = [v for _, v in spec.evaluate({"time": [0, 1], "x": [1.0, -2.0], "y": [3.0, -1.0]})]
    assert theirs == [-2.0, -1.0]  # -|x - y|
    x = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
    y = ast.Predicate(">", ast.Signal("y"), ast.Num(0.0))
    ours = compile_formula(ast.Iff(x, y)).robustness_signal(trace)
    np.testing.assert_array_equal(ours, [1.0, 1.0])  # min(max(-x, y), max(-y, x))
    assert not math.isclose(ours[0], theirs[0])


def test_sample_operators_match_rtamt_by_hand():
    trace = Trace([0, 1, 2, 3], {"x": [1.0, -2.0, 3.0, -1.0], "y": [0.0, 0.0, 0.0, 0.0]})
    x = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
    expected = {
        ast.Prev: [math.inf, 1.0, -2.0, 3.0],
        ast.Next: [-2.0, 3.0, -1.0, math.inf],
        ast.Rise: [1.0, -2.0, 2.0, -3.0],
        ast.Fall: [-1.0, 1.0, -3.0, 1.0],
    }
    for op, values in expected.items():
        np.testing.assert_array_equal(rtamt_robustness(op(x), trace), values)
        np.testing.assert_array_equal(compile_formula(op(x)).robustness_signal(trace), values)
