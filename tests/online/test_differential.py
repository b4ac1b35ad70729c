"""Online verdicts equal the offline engine exactly, in any chunking; RoSI and eager status.

The offline ``robustness_signal`` (itself tested bit for bit against the reference engine)
is the oracle: the verdicts a stream yields, concatenated with those of ``finish()``, must
be the same floats for random formulas (every operator, intervals, until variants, past and
future), uniform and non-uniform timestamps, random chunkings and batch sizes.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, parse
from mtlfalsify.online import OnlineMonitor, compiled, fast
from mtlfalsify.online import monitor as monitor_module
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, compile_formula
from mtlfalsify.syntax import ast
from tests.semantics import strategies
from tests.semantics.strategies import assert_same_signal, traces_and_formulas

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _cuts(draw: st.DrawFn, n: int) -> list[int]:
    """Chunk boundaries: one sample at a time, one chunk, or random sizes."""
    kind = draw(st.sampled_from(["single", "whole", "random"]))
    if kind == "single":
        return list(range(n + 1))
    if kind == "whole":
        return [0, n]
    inner = draw(st.lists(st.integers(0, n), max_size=6))
    return sorted({0, n, *inner})


def _chunk(trace, first: int, last: int, batched: bool) -> dict:
    return {name: trace[name][..., first:last] for name in trace.names}


def _feed(monitor: OnlineMonitor, trace, cuts: list[int], *, per_sample: bool, bounds=True):
    """Stream ``trace`` in the chunks ``cuts``; return the verdicts and the RoSI history."""
    times, values, rosi = [], [], []
    for first, last in itertools.pairwise(cuts):
        if per_sample and last - first == 1:
            sample = {name: trace[name][..., first] for name in trace.names}
            out = monitor.update(float(trace.times[first]), **sample)
        else:
            chunk = _chunk(trace, first, last, trace.batch_size is not None)
            out = monitor.update_many(trace.times[first:last], chunk)
        times.append(out.times)
        values.append(out.robustness)
        if bounds:  # (the queries evaluate staged samples: not in the staging test)
            rosi.append((monitor.interval(), monitor.status()))
    out = monitor.finish()
    times.append(out.times)
    values.append(out.robustness)
    return np.concatenate(times), np.concatenate(values, axis=-1), rosi


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=traces_and_formulas(), data=st.data())
def test_online_verdicts_equal_offline_signal(until, case, data):
    trace, formula = case
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    cuts = _cuts(data.draw, len(trace))
    block = data.draw(st.sampled_from([1, 1, 3, 8]))
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until, block=block)
    per_sample = data.draw(st.booleans())
    times, actual, _ = _feed(monitor, trace, cuts, per_sample=per_sample, bounds=False)
    np.testing.assert_array_equal(times, trace.times)
    assert_same_signal(actual, expected, formula)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=traces_and_formulas(), data=st.data())
def test_rosi_contains_final_values_and_tightens(case, data):
    trace, formula = case
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    expected = expected if trace.batch_size is not None else expected[None, :]
    cuts = _cuts(data.draw, len(trace))
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until)
    _, _, history = _feed(monitor, trace, cuts, per_sample=False)
    previous: dict[float, tuple] = {}
    for bounds, status in history:
        lo = bounds.lo if trace.batch_size is not None else bounds.lo[None, :]
        hi = bounds.hi if trace.batch_size is not None else bounds.hi[None, :]
        index = np.searchsorted(trace.times, bounds.times)
        final = expected[:, index]
        assert (lo <= final).all(), formula
        assert (final <= hi).all(), formula
        for k, t in enumerate(bounds.times):  # monotone: never looser than before
            if t in previous:
                assert (lo[:, k] >= previous[t][0]).all()
                assert (hi[:, k] <= previous[t][1]).all()
            previous[float(t)] = (lo[:, k], hi[:, k])
        start_lo, start_hi = (np.atleast_1d(v) for v in bounds.start)
        assert (start_lo <= expected[:, 0]).all()
        assert (expected[:, 0] <= start_hi).all()
        statuses = np.atleast_1d(status)
        assert not (statuses == "violated")[expected[:, 0] >= 0].any()  # never contradicted
        assert not (statuses == "satisfied")[expected[:, 0] <= 0].any()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=traces_and_formulas(), data=st.data())
def test_boolean_stream_equals_offline_satisfaction(case, data):
    trace, formula = case
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    expected = compile_formula(formula, until=until).satisfaction_signal(trace)
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until, boolean=True)
    _, values, _ = _feed(monitor, trace, _cuts(data.draw, len(trace)), per_sample=False)
    # exactly +1 / -1, empty windows and true/false included (docs/semantics.md)
    np.testing.assert_array_equal(values, np.where(expected, 1.0, -1.0), err_msg=str(formula))


# --------------------------------------------------------------------------- fast path
# update() on a monitor with block=1 runs the per-sample nodes of mtlfalsify/online/fast.py
# (Python floats for one stream, (B,) arrays for a batch) on the fragment below; these
# formulas are built inside it, so every drawn case exercises them, and the chunk engine
# they keep in step is synced every few samples (SYNC_BLOCK patched small).

_BOUNDED = st.one_of(
    st.builds(
        lambda lo, width: ast.Interval(float(lo), float(lo + width)),
        st.integers(0, 4),
        st.integers(0, 6),
    ),
    st.builds(
        lambda lo, width: ast.Interval(lo, round(lo + width, 2)),
        st.integers(0, 300).map(lambda v: v / 100),
        st.integers(0, 300).map(lambda v: v / 100),
    ),
)
_FROM_ZERO = st.integers(0, 8).map(lambda b: ast.Interval(0.0, float(b)))
_PAST = st.one_of(
    _BOUNDED,
    st.just(ast.Interval()),
    st.integers(0, 3).map(lambda lo: ast.Interval(float(lo), math.inf)),
)


def _fast_extend(inner):
    binary = [ast.And, ast.Or, ast.Implies, ast.Iff]
    return st.one_of(
        inner.map(ast.Not),
        st.builds(lambda op, left, right: op(left, right), st.sampled_from(binary), inner, inner),
        st.builds(ast.Always, inner, _BOUNDED),
        st.builds(ast.Eventually, inner, _BOUNDED),
        st.builds(ast.Until, inner, inner, _FROM_ZERO),
        st.builds(ast.Until, inner, inner, _FROM_ZERO),
        st.builds(ast.Historically, inner, _PAST),
        st.builds(ast.Once, inner, _PAST),
        st.builds(lambda op, a: op(a), st.sampled_from(strategies.SAMPLE_OPS), inner),
    )


def _fast_combine(draw, left, right):
    """One operator of the fast path's fragment over pool members (a DAG's next node)."""
    kind = draw(st.sampled_from(["not", "binary", "G", "F", "U", "U", "H", "O", "sample"]))
    if kind == "not":
        return ast.Not(left)
    if kind == "sample":
        return draw(st.sampled_from(strategies.SAMPLE_OPS))(left)
    if kind == "binary":
        return draw(st.sampled_from([ast.And, ast.Or, ast.Implies, ast.Iff]))(left, right)
    if kind == "U":
        return ast.Until(left, right, draw(_FROM_ZERO))
    if kind in ("G", "F"):
        return (ast.Always if kind == "G" else ast.Eventually)(left, draw(_BOUNDED))
    return (ast.Historically if kind == "H" else ast.Once)(left, draw(_PAST))


#: Trees and DAGs (shared sub-formulas: a shared node is stepped once per sample) in the
#: fragment of the per-sample path.
FAST_FORMULAS = st.one_of(
    st.recursive(strategies._atoms(), _fast_extend, max_leaves=5),
    strategies.dags(_fast_combine),
)


@st.composite
def fast_cases(draw):
    trace = draw(strategies.traces())
    return trace, strategies.scaled(draw(FAST_FORMULAS), strategies.sampling_unit(trace))


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=fast_cases(), data=st.data())
def test_fast_path_equals_offline_signal(until, case, data):
    trace, formula = case
    sync = data.draw(st.sampled_from([1, 3, 7, 4096]))
    python_nodes = data.draw(st.booleans())  # one stream: the Python nodes, not compiled
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    with pytest.MonkeyPatch.context() as patch:  # sync and trim every few samples
        patch.setattr(monitor_module, "SYNC_BLOCK", sync)
        patch.setattr(monitor_module, "SYNC_BLOCK_BATCH", sync)
        patch.setattr(fast, "TRIM_AFTER", 4)
        patch.setattr(compiled, "INITIAL_CAPACITY", 2)  # the rings grow as the stream goes
        if python_nodes:
            patch.setattr(compiled, "build", lambda formula, until: None)
        monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until)
    assert monitor._fast is not None, formula  # the fast path runs
    # one sample at a time, with RoSI / status queries now and then (they sync the chunk
    # engine), then maybe a chunk (the fast path ends there) and the end of the stream
    n = len(trace)
    switch = data.draw(st.integers(0, n))
    query = data.draw(st.sampled_from([0, 2, 5]))
    times, values = [], []
    for i in range(switch):
        sample = {name: trace[name][..., i] for name in trace.names}
        out = monitor.update(float(trace.times[i]), **sample)
        times.append(out.times)
        values.append(out.robustness)
        if query and i % query == 0:  # the RoSI then comes from the chunk engine
            _check_bounds(monitor.interval(), expected, trace)
            status = np.atleast_1d(monitor.status())
            first = np.atleast_1d(expected[..., 0])
            assert not (status == "violated")[first >= 0].any()
            assert not (status == "satisfied")[first <= 0].any()
    if switch < n:
        out = monitor.update_many(
            trace.times[switch:], {name: trace[name][..., switch:] for name in trace.names}
        )
        times.append(out.times)
        values.append(out.robustness)
    out = monitor.finish()
    times.append(out.times)
    values.append(out.robustness)
    np.testing.assert_array_equal(np.concatenate(times), trace.times)
    assert_same_signal(np.concatenate(values, axis=-1), expected, formula)


def _check_bounds(bounds, expected, trace) -> None:
    """The RoSI of every pending sample (and of the first) contains its final value."""
    final = expected[..., np.searchsorted(trace.times, bounds.times)]
    assert (bounds.lo <= final).all()
    assert (final <= bounds.hi).all()
    assert (np.asarray(bounds.start[0]) <= expected[..., 0]).all()
    assert (expected[..., 0] <= np.asarray(bounds.start[1])).all()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=fast_cases(), data=st.data())
def test_fast_path_verdicts_are_those_the_chunk_engine_finalises(case, data):
    """The per-sample path emits each verdict at the same update as the chunk engine."""
    trace, formula = case
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    fast_monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until)
    chunk_monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until)
    chunk_monitor._fast = None
    for i in range(len(trace)):
        sample = {name: trace[name][..., i] for name in trace.names}
        got = fast_monitor.update(float(trace.times[i]), **sample)
        want = chunk_monitor.update(float(trace.times[i]), **sample)
        np.testing.assert_array_equal(got.times, want.times)
        np.testing.assert_array_equal(got.robustness, want.robustness)


@pytest.mark.parametrize(
    "text",
    [
        "G[0,1000] (x > 0)",
        "G[0,1000] (x > 0.5 -> F[0,100] (x < 0))",
        "(x < 0.5) U[0,1000] (x < 0)",
        "H[0, 3] (x > 0) | O (x < -1)",
    ],
)
def test_benchmark_formulas_take_the_fast_path(text):
    assert parse(text).online()._fast is not None
    assert parse(text).online(batch=4)._fast is not None
    compiled_engine = isinstance(parse(text).online()._fast, compiled.CompiledEngine)
    assert compiled_engine == ("H" not in text)  # past operators: the Python nodes


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # hand-computed: G over [i, i + 2] (truncated at the end), F over [i, i + 1]
        ("G[0, 2] (x > 0)", [-1.0, -1.0, -1.0, 2.0, 4.0]),
        ("F[0, 1] (x < 0)", [-1.0, 1.0, 1.0, -2.0, -4.0]),
        # strict until: max(psi_i, RU(i + 1, i + 2)), psi = -x, phi = x - 2; e.g. at 0:
        # max(-1, max(psi_1, min(psi_2, phi_1))) = max(-1, max(-3, min(1, 1))) = 1
        ("(x > 2) U[0, 2] (x < 0)", [1.0, 1.0, 1.0, -2.0, -4.0]),
    ],
)
def test_compiled_engine_hand_computed(text, expected):
    """x = 1, 3, -1, 2, 4 at t = 0..4; every verdict final one window after its sample."""
    monitor = parse(text).online(until="strict")
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    got = [monitor.update(float(t), x=v) for t, v in enumerate([1.0, 3.0, -1.0, 2.0, 4.0])]
    got.append(monitor.finish())
    np.testing.assert_array_equal(np.concatenate([g.robustness for g in got]), expected)


@pytest.mark.parametrize("chunk", [1, 37])
def test_compiled_rings_grow_for_a_dense_window(monkeypatch, chunk):
    """A burst of samples inside one window outgrows the rings; nothing read is lost."""
    monkeypatch.setattr(compiled, "INITIAL_CAPACITY", 4)
    text = "G[0, 1] (x > 0.5 -> F[0, 0.5] (x < 0)) & (x < 2) U[0, 1] (x < 0)"
    times = np.concatenate([np.arange(5.0), 5.0 + np.arange(200) / 400, 6.0 + np.arange(5.0)])
    x = np.sin(np.arange(times.size) * 0.7) * 2
    spec = parse(text)
    monitor = spec.online()
    assert isinstance(monitor._fast, compiled.CompiledEngine)
    if chunk == 1:
        got = [monitor.update(float(t), x=float(v)) for t, v in zip(times, x, strict=True)]
    else:
        got = [
            monitor.update_many(times[i : i + chunk], {"x": x[i : i + chunk]})
            for i in range(0, times.size, chunk)
        ]
    assert monitor._fast.rings.shape[1] >= 256  # (the window held 200 samples)
    got.append(monitor.finish())
    expected = spec.robustness_signal(Trace(times, {"x": x}))
    np.testing.assert_array_equal(np.concatenate([g.robustness for g in got]), expected)


@pytest.mark.parametrize(
    ("text", "compiled_for_one_stream"),
    [
        ("(x > 0) S (x < 1)", False),
        ("(x > 0) U[1, 3] (x < 1)", False),
        ("G (x > 0)", True),  # unbounded G/F: the compiled engine, final at finish()
        ("F (x > 0)", True),
    ],
)
def test_formulas_outside_the_fragment_take_the_chunk_path(text, compiled_for_one_stream):
    assert parse(text).online(batch=2)._fast is None
    engine = parse(text).online()._fast
    assert isinstance(engine, compiled.CompiledEngine) if compiled_for_one_stream else not engine


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_long_until_windows_at_the_end_and_in_bounds(until, data):
    """Until windows of 16+ samples: the end of the stream and the RoSI slices are long
    enough to take the uniform-window slice kernel (``nodes._streamed_until``)."""
    n = data.draw(st.integers(40, 90))
    width = data.draw(st.integers(14, 35))
    values = data.draw(st.lists(st.integers(-3, 3), min_size=2 * n, max_size=2 * n))
    step = data.draw(st.sampled_from([1.0, 0.1]))
    times = np.arange(n) * step
    x, y = np.asarray(values[:n], float), np.asarray(values[n:], float)
    formula = ast.Until(
        ast.Predicate(">", ast.Signal("x"), ast.Num(-2.0)),
        ast.Predicate(">", ast.Signal("y"), ast.Num(1.0)),
        ast.Interval(0.0, round(width * step, 10)),
    )
    trace = Trace(times, {"x": x, "y": y})
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    monitor = OnlineMonitor(formula, until=until)
    cut = data.draw(st.integers(1, n))
    got = [monitor.update_many(times[:cut], {"x": x[:cut], "y": y[:cut]})]
    _check_bounds(monitor.interval(), expected, trace)
    got.append(monitor.update_many(times[cut:], {"x": x[cut:], "y": y[cut:]}))
    got.append(monitor.finish())
    assert_same_signal(np.concatenate([g.robustness for g in got]), expected, formula)
