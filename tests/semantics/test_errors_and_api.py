"""Located errors (non-finite arithmetic, unknown variant, missing signal) and the Monitor API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mtlfalsify.errors import ConfigError, TraceError
from mtlfalsify.semantics import reference
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, Monitor, compile_formula
from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace

X = ast.Signal("x")


def fast(formula, trace, until="strict"):
    return compile_formula(formula, until=until).robustness_signal(trace)


ENGINES = [reference.robustness_signal, fast]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    ("expr", "text", "sample"),
    [
        (ast.Call("sqrt", (X,)), "sqrt(x)", 1),  # sqrt(-1) = nan
        (ast.BinOp("/", ast.Num(1.0), X), "(1.0 / x)", 2),  # 1 / 0 = inf
        (ast.Call("exp", (ast.BinOp("*", X, ast.Num(1000.0)),)), "exp((x * 1000.0))", 0),
        # the intermediate overflow is reported although exp(-inf) = 0 would hide it
        (ast.Call("exp", (ast.Neg(ast.Call("exp", (ast.BinOp("*", X, ast.Num(1e3)),))),)), "", 0),
    ],
)
def test_non_finite_arithmetic_is_a_located_trace_error(engine, expr, text, sample):
    trace = Trace([0.0, 0.5, 1.0], {"x": [4.0, -1.0, 0.0]})
    with pytest.raises(TraceError, match=f"sample {sample} \\(time") as info:
        engine(ast.Always(ast.Predicate(">", expr, ast.Num(0.0))), trace)
    assert text in str(info.value)
    assert "robustness is undefined" in str(info.value)


def test_non_finite_error_names_the_trace_of_a_batch_and_the_spec_position():
    span = ast.Span(3, 14)
    expr = ast.Call("sqrt", (X,), span=span)
    trace = Trace([0.0, 1.0], {"x": [[1.0, 1.0], [1.0, -2.0]]})
    with pytest.raises(TraceError, match=r"sample 1 .* of trace 1\b.*line 3, column 14"):
        fast(ast.Predicate(">", expr, ast.Num(0.0)), trace)


@pytest.mark.parametrize("engine", [reference.robustness_signal, reference.satisfaction_signal])
def test_unknown_until_variant_suggests_the_closest(engine):
    trace = Trace([0.0], {"x": [1.0]})
    with pytest.raises(ConfigError, match="did you mean 'non-strict'"):
        engine(ast.Const(True), trace, until="nonstrict")
    with pytest.raises(ConfigError, match="unknown until variant"):
        compile_formula(ast.Const(True), until="weak")


@pytest.mark.parametrize("engine", ENGINES)
def test_missing_signal_is_a_trace_error_with_suggestion(engine):
    trace = Trace([0.0], {"speed": [1.0]})
    formula = ast.Predicate(">", ast.Signal("sped"), ast.Num(0.0))
    with pytest.raises(TraceError, match="did you mean 'speed'"):
        engine(formula, trace)


def test_monitor_is_compiled_once_and_reused():
    formula = ast.Until(
        ast.Predicate(">", X, ast.Num(0.0)),
        ast.Predicate("<", ast.Signal("y"), X),
        ast.Interval(0, 2),
    )
    monitor = compile_formula(formula, until="non-strict")
    assert isinstance(monitor, Monitor)
    assert monitor.signals == frozenset({"x", "y"})
    assert monitor.until == "non-strict"
    assert set(UNTIL_VARIANTS) == {"strict", "non-strict", "inclusive"}
    rng = np.random.default_rng(3)
    for n in (1, 5, 40):
        trace = Trace(np.arange(n) * 0.5, {"x": rng.normal(size=n), "y": rng.normal(size=n)})
        np.testing.assert_array_equal(
            monitor.robustness_signal(trace),
            reference.robustness_signal(formula, trace, until="non-strict"),
        )


def test_shared_subformulas_compile_to_one_instruction():
    shared = ast.Always(ast.Predicate(">", X, ast.Num(0.0)), ast.Interval(0, 1))
    twice = compile_formula(ast.And(shared, ast.Or(shared, ast.Not(shared))))
    once = compile_formula(shared)
    # And, Or, Not on top of the shared G and its predicate
    assert len(twice._program) == len(once._program) + 3


def test_signal_free_subformulas_are_folded_at_compile_time():
    folded = compile_formula(
        ast.And(ast.Predicate("<", ast.Num(1.0), ast.Num(3.0)), ast.Const(True))
    )
    assert folded._constants[folded._output] == (2.0, 1.0)
    trace = Trace([0.0, 1.0], {})
    np.testing.assert_array_equal(folded.robustness_signal(trace), [2.0, 2.0])
    np.testing.assert_array_equal(folded.satisfaction_signal(trace), [True, True])


def test_result_is_a_fresh_writable_array():
    trace = Trace([0.0, 1.0], {"x": [1.0, 2.0]})
    out = compile_formula(ast.Predicate(">", X, ast.Num(0.0))).robustness_signal(trace)
    out[0] = math.nan
    np.testing.assert_array_equal(trace["x"], [1.0, 2.0])


def test_in_place_arithmetic_never_overwrites_shared_values_or_trace_data():
    y = ast.Signal("y")
    double = ast.BinOp("*", X, ast.Num(2.0))  # read by three parents: never overwritten
    total = ast.BinOp("+", double, y)  # read by two predicates
    fresh = ast.BinOp("-", ast.BinOp("*", y, y), ast.Num(1.0))  # single use: reused in place
    formula = ast.And(
        ast.And(ast.Predicate(">", total, ast.Num(0.0)), ast.Predicate("<", total, fresh)),
        ast.Always(
            ast.Or(
                ast.Predicate(">=", ast.Call("abs", (double,)), ast.Neg(double)),
                ast.Predicate("==", ast.Call("min", (total, ast.Num(1.0))), y),
            ),
            ast.Interval(0.0, 1.0),
        ),
    )
    rng = np.random.default_rng(11)
    data = {"x": rng.normal(size=(3, 30)), "y": rng.normal(size=(3, 30))}
    trace = Trace(np.arange(30) * 0.1, data)
    before = {name: trace[name].copy() for name in trace}
    monitor = compile_formula(formula)
    np.testing.assert_array_equal(
        monitor.robustness_signal(trace), reference.robustness_signal(formula, trace)
    )
    np.testing.assert_array_equal(
        monitor.robustness_signal(trace), reference.robustness_signal(formula, trace)
    )
    for name, values in before.items():
        np.testing.assert_array_equal(trace[name], values)


@pytest.mark.parametrize("exponent", [2.0, 0.5, -1.0])
@pytest.mark.parametrize("engine", ENGINES)
def test_power_gives_the_same_floats_on_one_sample_as_on_a_long_trace(engine, exponent):
    """numpy's power into a one-element input takes a fast path for 2, 0.5 and -1 (b*b,
    sqrt, 1/b) that differs from pow in the last bit on ~5% of bases: ``^`` must not use it."""
    y = ast.Signal("y")
    formula = ast.Predicate(">", ast.BinOp("^", ast.BinOp("+", X, ast.Num(0.0)), y), ast.Num(0.0))
    bases = np.random.default_rng(0).uniform(0.1, 10.0, 400)
    long = Trace(np.arange(400.0), {"x": bases, "y": np.full(400, exponent)})
    whole = engine(formula, long)
    ones = [engine(formula, Trace([0.0], {"x": [b], "y": [exponent]}))[0] for b in bases]
    np.testing.assert_array_equal(np.asarray(ones), whole)
    np.testing.assert_array_equal(whole, np.power(bases, np.full(400, exponent)))
