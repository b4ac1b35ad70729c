"""Online verdicts equal offline for streams that start anywhere: negative or offset times.

Every stream of :mod:`tests.online.test_differential` starts at time 0 or 3; nothing in the
window rule depends on where a stream starts, so the online engines must not either. A
bounded since once carried a virtual sample at time 0 into its slices: harmless for times
after 0, out of order (and a wrong ``-inf``) for negative ones. These tests shift the drawn
traces to negative, fractional and large start times and feed them through every online
path -- the chunk engine (chunks, one sample at a time, staged), the per-sample Python nodes
(one stream and a batch), the compiled engine (per sample and per chunk) and the Boolean
mode -- asserting exact equality with the offline engine.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, parse
from mtlfalsify.online import OnlineMonitor, compiled, fast
from mtlfalsify.online import monitor as monitor_module
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, compile_formula
from mtlfalsify.syntax import ast
from tests.online.test_differential import _BOUNDED, _PAST, _cuts, _fast_extend, _feed, fast_cases
from tests.semantics import strategies
from tests.semantics.strategies import assert_same_signal, traces_and_formulas

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Where a stream starts: before 0 (the audit's -0.3), far before, fractional, far after.
OFFSETS = st.sampled_from([-0.4, -0.3, -1.0, -7.25, -1000.5, -1e6, 0.7, 12345.125])


def _shifted(trace: Trace, offset: float) -> Trace:
    """``trace`` with every time moved by ``offset`` (the same signals)."""
    return Trace(trace.times + offset, {name: trace[name] for name in trace.names})


def test_bounded_since_at_negative_times_hand_computed():
    """The audit's case: S[0, 0] is psi at the sample itself, 0.2 at t = -0.1 (not -inf)."""
    spec = parse("(x > 0) S[0, 0] (y > 0)")
    times, x, y = [-0.3, -0.2, -0.1], [1.0, -1.0, 0.5], [-0.5, -0.6, 0.2]
    monitor = spec.online()
    got = [monitor.update(t, x=a, y=b) for t, a, b in zip(times, x, y, strict=True)]
    got.append(monitor.finish())
    assert np.concatenate([g.robustness for g in got]).tolist() == [-0.5, -0.6, 0.2]
    assert spec.robustness_signal(Trace(times, {"x": x, "y": y})).tolist() == [-0.5, -0.6, 0.2]


@pytest.mark.parametrize(
    "text", ["G[0, 1] ((x > 0) S[0, 0] (y > 0))", "(x > 0) S[0, 0.15] (y > 0)"]
)
@pytest.mark.parametrize("block", [1, 2])
def test_since_at_negative_times_per_sample_and_staged(text, block):
    spec = parse(text)
    times = np.array([-0.3, -0.2, -0.1, 0.0, 0.1])
    x, y = np.array([1.0, -1.0, 0.5, 2.0, -3.0]), np.array([-0.5, -0.6, 0.2, 0.4, -1.0])
    monitor = spec.online(block=block)
    got = [
        monitor.update(float(t), x=float(a), y=float(b))
        for t, a, b in zip(times, x, y, strict=True)
    ]
    got.append(monitor.finish())
    expected = spec.robustness_signal(Trace(times, {"x": x, "y": y}))
    np.testing.assert_array_equal(np.concatenate([g.robustness for g in got]), expected)


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=traces_and_formulas(), offset=OFFSETS, data=st.data())
def test_chunk_engine_at_any_start_time(until, case, offset, data):
    """Every formula (S included) on the chunk engine: chunks, single samples, staging."""
    trace, formula = case
    trace = _shifted(trace, offset)
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    block = data.draw(st.sampled_from([1, 3]))
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until, block=block)
    monitor._fast = None  # (block 1: the chunk engine for update() too)
    monitor._lazy = False
    cuts = _cuts(data.draw, len(trace))
    times, actual, _ = _feed(monitor, trace, cuts, per_sample=data.draw(st.booleans()))
    np.testing.assert_array_equal(times, trace.times)
    assert_same_signal(actual, expected, formula)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=traces_and_formulas(), offset=OFFSETS, data=st.data())
def test_boolean_mode_at_any_start_time(case, offset, data):
    trace, formula = case
    trace = _shifted(trace, offset)
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    expected = compile_formula(formula, until=until).satisfaction_signal(trace)
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until, boolean=True)
    cuts = _cuts(data.draw, len(trace))
    _, values, _ = _feed(monitor, trace, cuts, per_sample=data.draw(st.booleans()))
    np.testing.assert_array_equal(values, np.where(expected, 1.0, -1.0), err_msg=str(formula))


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=fast_cases(), offset=OFFSETS, data=st.data())
def test_per_sample_paths_at_any_start_time(engine, until, case, offset, data):
    """The compiled engine and the Python nodes (one stream or a batch), sample by sample
    then in chunks, with the chunk engine synced every few samples."""
    trace, formula = case
    trace = _shifted(trace, offset)
    if engine == "compiled" and trace.batch_size is not None:  # (one stream only)
        trace = Trace(trace.times, {name: trace[name][0] for name in trace.names})
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    sync = data.draw(st.sampled_from([1, 3, 4096]))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(monitor_module, "SYNC_BLOCK", sync)
        patch.setattr(monitor_module, "SYNC_BLOCK_BATCH", sync)
        patch.setattr(fast, "TRIM_AFTER", 4)
        patch.setattr(compiled, "INITIAL_CAPACITY", 2)
        if engine == "python":
            patch.setattr(compiled, "build", lambda formula, until: None)
        monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until)
    compiled_formula = compiled.build(formula, until) is not None
    if engine == "compiled":
        assert isinstance(monitor._fast, compiled.CompiledEngine) == compiled_formula
    else:
        assert isinstance(monitor._fast, fast.Engine), formula
    n = len(trace)
    switch = data.draw(st.integers(0, n))  # one sample at a time up to here, then chunks
    cuts = [*range(switch + 1), *(switch + c for c in _cuts(data.draw, n - switch)[1:])]
    times, actual, _ = _feed(monitor, trace, cuts, per_sample=True, bounds=data.draw(st.booleans()))
    np.testing.assert_array_equal(times, trace.times)
    assert_same_signal(actual, expected, formula)


_INNER = st.recursive(strategies._atoms(), _fast_extend, max_leaves=3)


@st.composite
def since_cases(draw):
    """A trace and a formula with a since at or near its root, intervals in sampling steps."""
    trace = draw(strategies.traces())
    interval = draw(_PAST)
    formula = ast.Since(draw(_INNER), draw(_INNER), interval)
    wrap = draw(st.sampled_from(["none", "not", "G", "H", "and"]))
    if wrap == "not":
        formula = ast.Not(formula)
    elif wrap == "G":
        formula = ast.Always(formula, draw(_BOUNDED))
    elif wrap == "H":
        formula = ast.Historically(formula, draw(_PAST))
    elif wrap == "and":
        formula = ast.And(formula, draw(_INNER))
    return trace, strategies.scaled(formula, strategies.sampling_unit(trace))


@pytest.mark.parametrize("until", UNTIL_VARIANTS)
@SETTINGS
@given(case=since_cases(), offset=OFFSETS, data=st.data())
def test_since_at_any_start_time(until, case, offset, data):
    """Since, bounded or not, wrapped or not, in any chunking and staging."""
    trace, formula = case
    trace = _shifted(trace, offset)
    expected = compile_formula(formula, until=until).robustness_signal(trace)
    block = data.draw(st.sampled_from([1, 3]))
    monitor = OnlineMonitor(formula, batch=trace.batch_size, until=until, block=block)
    cuts = _cuts(data.draw, len(trace))
    times, actual, _ = _feed(monitor, trace, cuts, per_sample=data.draw(st.booleans()))
    np.testing.assert_array_equal(times, trace.times)
    assert_same_signal(actual, expected, formula)
