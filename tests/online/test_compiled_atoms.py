"""Arithmetic atoms and unbounded ``G``/``F`` on the compiled one-stream engine.

Random formulas whose atoms are arithmetic (every operation and function of the language,
values that overflow, zeros of both signs), ``true``/``false`` and signal-free predicates,
under connectives, ``G``/``F`` over bounded and unbounded intervals and ``U[0, b]``: the
monitor runs them compiled (checked), and in any mix of per-sample updates and chunks its
verdicts at each call (and its RoSI and status) are those of the chunk engine, the whole
stream's equal the offline ``robustness_signal`` (each atom's values bit for bit:
test_scalar_expr.py), and a sample or chunk offline rejects raises the chunk path's located
error and leaves the monitor unchanged.
"""

from __future__ import annotations

import functools
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, load_all, parse
from mtlfalsify.errors import TraceError
from mtlfalsify.online import OnlineMonitor, compiled, scalar_expr
from mtlfalsify.online.nodes import is_plain
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, compile_formula
from mtlfalsify.syntax import ast
from tests.online.test_scalar_expr import PREDICATES, SIGNALS, VALUES

SPECS = Path(__file__).resolve().parents[2] / "specs"

_SIMPLE = st.builds(
    ast.Predicate,
    st.sampled_from(ast.COMPARISONS),
    st.sampled_from(SIGNALS).map(ast.Signal),
    st.integers(-2, 2).map(lambda v: ast.Num(float(v))),
)
_ATOMS = st.one_of(PREDICATES, PREDICATES, _SIMPLE, st.booleans().map(ast.Const))
_WINDOWS = st.one_of(
    st.builds(
        lambda lo, w: ast.Interval(float(lo), float(lo + w)), st.integers(0, 3), st.integers(0, 4)
    ),
    st.just(ast.Interval()),  # [0, inf)
    st.integers(1, 3).map(lambda lo: ast.Interval(float(lo), math.inf)),
)


def _extend(inner):
    binary = [ast.And, ast.Or, ast.Implies, ast.Iff]
    return st.one_of(
        inner.map(ast.Not),
        st.builds(lambda op, left, right: op(left, right), st.sampled_from(binary), inner, inner),
        st.builds(ast.Always, inner, _WINDOWS),
        st.builds(ast.Eventually, inner, _WINDOWS),
        st.builds(ast.Until, inner, inner, st.integers(0, 4).map(lambda b: ast.Interval(0.0, b))),
    )


FORMULAS = st.recursive(_ATOMS, _extend, max_leaves=4)


@st.composite
def _traces(draw: st.DrawFn) -> Trace:
    """One stream, uniform or not, with values some arithmetic rejects (overflow, 1 / 0)."""
    n = draw(st.integers(1, 24))
    steps = draw(st.lists(st.sampled_from([0.25, 0.5, 1.0, 1.5]), min_size=n, max_size=n))
    columns = {name: draw(st.lists(VALUES, min_size=n, max_size=n)) for name in SIGNALS}
    return Trace(np.cumsum(steps) - steps[0], columns)


def _atoms(formula):
    if isinstance(formula, (ast.Predicate, ast.Const)):
        yield formula
    for child in ast.children(formula):
        if isinstance(child, ast.FORMULA_TYPES):
            yield from _atoms(child)


def _compiles(formula) -> bool:
    """The oracle of what runs compiled: formulas over signals whose every atom is plain,
    constant with a value offline accepts, or compiled by scalar_expr."""
    if not ast.signals_of(formula):
        return False
    one = Trace(np.zeros(1), {name: [0.0] for name in SIGNALS})
    for atom in _atoms(formula):
        if isinstance(atom, ast.Const) or (is_plain(atom) and ast.signals_of(atom)):
            continue
        if not ast.signals_of(atom):
            try:
                compile_formula(atom).robustness_signal(one)
            except TraceError:
                return False
        elif scalar_expr.compile_predicate(atom) is None:
            return False
    return True


def _bits(values) -> np.ndarray:
    return np.asarray(values, np.float64).view(np.int64)


def _same(got, want) -> None:
    """The same verdicts (equal floats: connectives may pick the other zero, see fast.py)."""
    np.testing.assert_array_equal(got.times, want.times)
    np.testing.assert_array_equal(got.robustness, want.robustness)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formula=FORMULAS, trace=_traces(), data=st.data())
def test_compiled_arithmetic_equals_the_chunk_engine_and_offline(formula, trace, data):
    # exp and pow are exact on the numpy side and on the side this machine measures; a forced
    # libm side where libm disagrees is checked against libm (tests/online/test_scalar_expr.py)
    exact = scalar_expr.libm_side() == "numpy" or scalar_expr.libm_agrees()
    uses_libm = "op='^'" in repr(formula) or "func='exp'" in repr(formula)
    assume(exact or not uses_libm)
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(compiled, "INITIAL_CAPACITY", 2)  # the rings grow as the stream goes
        monitor = OnlineMonitor(formula, until=until)
    assert isinstance(monitor._fast, compiled.CompiledEngine) == _compiles(formula), formula
    reference = OnlineMonitor(formula, until=until)
    reference._fast = None  # the chunk engine alone
    n = len(trace)
    cuts = sorted({0, n, *data.draw(st.lists(st.integers(0, n), max_size=5))})
    taken: list[int] = []
    got, want = [], []

    def feed(call, *args, **kwargs):
        """One call on both monitors: the same verdicts, or the same located error."""
        error = None
        try:
            expected = getattr(reference, call)(*args, **kwargs)
        except TraceError as caught:
            error = str(caught)
        if error is not None:
            with pytest.raises(TraceError) as raised:
                getattr(monitor, call)(*args, **kwargs)
            assert str(raised.value) == error
            return False
        got.append(getattr(monitor, call)(*args, **kwargs))
        want.append(expected)
        _same(got[-1], want[-1])
        if call != "finish" and data.draw(st.booleans()):  # RoSI and status: the same too
            bounds, expected_bounds = monitor.interval(), reference.interval()
            for field in ("times", "lo", "hi", "start"):
                got_field, want_field = getattr(bounds, field), getattr(expected_bounds, field)
                np.testing.assert_array_equal(got_field, want_field)
            assert monitor.status() == reference.status()
        return True

    for first, last in itertools.pairwise(cuts):
        if last - first > 1 and data.draw(st.booleans()):
            chunk = {name: trace[name][first:last] for name in SIGNALS}
            if feed("update_many", trace.times[first:last], chunk):
                taken.extend(range(first, last))
                continue
        for i in range(first, last):  # (a rejected chunk: its samples one by one)
            sample = {name: float(trace[name][i]) for name in SIGNALS}
            if feed("update", float(trace.times[i]), **sample):
                taken.append(i)
    feed("finish")
    if taken:  # the samples taken, as one trace: the offline signal, bit for bit
        kept = Trace(trace.times[taken], {name: trace[name][taken] for name in SIGNALS})
        expected = compile_formula(formula, until=until).robustness_signal(kept)
        np.testing.assert_array_equal(np.concatenate([v.times for v in got]), kept.times)
        actual = np.concatenate([v.robustness for v in got])
        np.testing.assert_array_equal(actual, expected, err_msg=str(formula))


def test_safe_distance_spec_runs_compiled_and_equals_offline():
    """specs/frarl/ba.mtl's unbounded ``G (gap >= s_safe)``: final at the end, offline's floats."""
    spec = load_all(SPECS / "frarl" / "ba.mtl")["safe_distance"]
    rng = np.random.default_rng(7)
    columns = {name: rng.uniform(0.0, 30.0, 300) for name in spec.signals}
    trace = Trace(np.arange(300) * 0.04, columns)
    expected = spec.robustness_signal(trace)
    monitor = spec.online()
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    for i, t in enumerate(trace.times.tolist()):  # nothing is final before the end
        assert not len(monitor.update(t, **{k: float(v[i]) for k, v in columns.items()}))
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    np.testing.assert_array_equal(_bits(monitor.finish().robustness), _bits(expected))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # x = 1, 3, -1, 2, 4: x * x - 2 = -1, 7, -1, 2, 14; G: the minimum from i on
        ("G (x * x > 2)", [-1.0, -1.0, -1.0, 2.0, 14.0]),
        # 1 - x = 0, -2, 2, -1, -3, the maximum over [i + 1, end] (empty at the last: -inf)
        ("F[1, inf] (x - 1 < 0)", [2.0, 2.0, -1.0, -3.0, -math.inf]),
        # true is +inf, so the conjunction is G's minimum of x / 2 over [i, i + 1]
        ("true & G[0, 1] (x / 2 > 0)", [0.5, -0.5, -0.5, 1.0, 2.0]),
    ],
)
def test_hand_computed(text, expected):
    monitor = parse(text).online()
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    got = [monitor.update(float(t), x=v) for t, v in enumerate([1.0, 3.0, -1.0, 2.0, 4.0])]
    got.append(monitor.finish())
    np.testing.assert_array_equal(np.concatenate([g.robustness for g in got]), expected)


def test_rejected_samples_leave_the_compiled_engine_on():
    """``sqrt`` of a negative: the chunk path's error, per sample and per chunk; it goes on."""
    monitor = parse("G[0, 1] (sqrt(x) > 1)").online()
    monitor.update(0.0, x=4.0)
    with pytest.raises(TraceError, match="at sample 1 "):
        monitor.update(1.0, x=-1.0)
    with pytest.raises(TraceError, match="at sample 2 "):
        monitor.update_many([1.0, 2.0], {"x": [1.0, -4.0]})
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    out = [monitor.update(1.0, x=9.0), monitor.update_many([2.0, 3.0], {"x": [16.0, 0.0]})]
    out.append(monitor.finish())
    np.testing.assert_array_equal(np.concatenate([o.robustness for o in out]), [1.0, 2.0, -1, -1])


def test_chunks_of_an_unbounded_formula_take_the_chunk_engine_without_numba():
    """Nothing is final before finish(): chunks go to the chunk engine (linear in the
    stream), and the compiled engine, never called, never loads its numba kernels."""
    monitor = parse("G (x * x > 2)").online()
    engine = monitor._fast
    assert isinstance(engine._step_kernel, functools.partial)  # (the loading stand-in)
    assert not len(monitor.update_many([0.0, 1.0], {"x": [1.0, 3.0]}))
    assert monitor._fast is None
    assert isinstance(engine._step_kernel, functools.partial)
    np.testing.assert_array_equal(monitor.finish().robustness, [-1.0, 7.0])
