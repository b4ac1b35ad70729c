"""The compiled per-sample call (mtlfalsify.online.stepper) and the kept table behind it.

Numpy scalars (and ints) take the same compiled path as Python floats, with the same floats:
on random formulas of the compiled fragment (plain and arithmetic atoms, connectives,
bounded and unbounded ``G``/``F``, ``U[0, b]``) a stream fed numpy scalars of every kind
gives the verdicts and errors of the same stream fed the float64 values they stand for, on
both sides of the libm decision, without leaving the inline path; on the exact sides the
verdicts equal the reference engine's on the samples taken, with the kept table synced
every few samples, the rings growing and queries in between. The kept table and the
steady-state verdict object have their own small tests.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, machine, parse
from mtlfalsify.errors import TraceError
from mtlfalsify.online import OnlineMonitor, compiled
from mtlfalsify.online import monitor as monitor_module
from mtlfalsify.online.kept import KeptSamples
from mtlfalsify.semantics import reference
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS
from mtlfalsify.syntax import ast
from tests.online.test_compiled_atoms import FORMULAS, SIGNALS, _compiles, _traces
from tests.semantics.strategies import assert_same_signal

#: How a number may arrive: the constructor of each kind (ints only for whole values).
KINDS = {
    "float": float,
    "float64": np.float64,
    "float32": np.float32,
    "float16": np.float16,
    "int": int,
    "int64": np.int64,
    "uint8": np.uint8,
}


def _as_kind(value: float, kind: str):
    """``value`` as ``kind`` (rounded first for an int kind, where it fits)."""
    if kind in ("int", "int64", "uint8"):
        whole = round(value)
        if kind == "uint8" and not 0 <= whole < 256:
            return float(value)
        if kind == "int64" and abs(whole) >= 2**62:
            return float(value)
        return KINDS[kind](whole)
    with np.errstate(over="ignore"):
        return KINDS[kind](value)


def _draw_samples(data, trace: Trace) -> list[tuple[object, dict]]:
    """The trace's samples, each time and value of a drawn kind."""
    kinds = st.sampled_from(sorted(KINDS))
    samples = []
    for i in range(len(trace)):
        time = float(trace.times[i])
        time_kind = data.draw(kinds)
        if time_kind in ("float64", "float32") and float(KINDS[time_kind](time)) == time:
            time = KINDS[time_kind](time)  # (times stay exact: a time kind that keeps it)
        values = {name: _as_kind(float(trace[name][i]), data.draw(kinds)) for name in SIGNALS}
        samples.append((time, values))
    return samples


def _floats(sample: dict) -> dict:
    """The float64 values a sample stands for (as the chunk path converts them)."""
    return {name: float(np.asarray(value, np.float64)) for name, value in sample.items()}


def _counting(monitor: OnlineMonitor, name: str) -> list:
    """Count the calls of one of ``monitor``'s methods (a list of their arguments)."""
    calls: list = []
    method = getattr(monitor, name)

    def counted(*args, **kwargs):
        calls.append(args)
        return method(*args, **kwargs)

    setattr(monitor, name, counted)
    return calls


@pytest.mark.parametrize("side", ["libm", "numpy"])
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formula=FORMULAS, trace=_traces(), data=st.data())
def test_numpy_scalars_take_the_inline_path_with_the_floats_they_stand_for(
    side, formula, trace, data
):
    if not _compiles(formula):
        return
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(machine.LIBM_VARIABLE, side)
        monitor = OnlineMonitor(formula)
        floats = OnlineMonitor(formula)
    converted = _counting(monitor, "_update_converted")
    taken = 0
    for time, sample in _draw_samples(data, trace):
        error = None
        try:
            expected = floats.update(float(time), **_floats(sample))
        except TraceError as caught:
            error = str(caught)
        if error is not None:
            with pytest.raises(TraceError) as raised:
                monitor.update(time, **sample)
            assert str(raised.value) == error
            continue
        got = monitor.update(time, **sample)
        taken += 1
        np.testing.assert_array_equal(got.times, expected.times)
        np.testing.assert_array_equal(got.robustness, expected.robustness)
    got, expected = monitor.finish(), floats.finish()
    np.testing.assert_array_equal(got.robustness, expected.robustness)
    # every number kind went into the slots as it was: only the first sample (which makes
    # the compiled call) and refused ones took the checked path
    assert len(converted) <= 1 + (len(trace) - taken), converted


@pytest.mark.parametrize("side", ["numpy", "auto"])  # (exact on any CPU: test_scalar_expr.py)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formula=FORMULAS, trace=_traces(), data=st.data())
def test_compiled_step_equals_the_reference_engine(side, formula, trace, data):
    if not _compiles(formula):
        return
    until = data.draw(st.sampled_from(UNTIL_VARIANTS))
    sync = data.draw(st.sampled_from([1, 2, 5, 4096]))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(machine.LIBM_VARIABLE, side)
        patch.setattr(monitor_module, "SYNC_BLOCK", sync)  # the kept table fills, is forgotten
        patch.setattr(compiled, "INITIAL_CAPACITY", 2)  # the rings grow as the stream goes
        monitor = OnlineMonitor(formula, until=until)
        samples = _draw_samples(data, trace)
        query = data.draw(st.sampled_from([0, 3]))  # RoSI: the chunk engine catches up
        chunk_at = data.draw(st.integers(0, len(trace)))
        taken: dict[int, dict] = {}  # sample -> the float64 values the monitor took
        rho = []
        for i, (time, sample) in enumerate(samples):
            if i == chunk_at and i + 1 < len(trace):  # a chunk through the compiled engine
                chunk = {name: trace[name][i : i + 2] for name in SIGNALS}
                try:
                    rho.append(monitor.update_many(trace.times[i : i + 2], chunk).robustness)
                except TraceError:
                    pass
                else:
                    for k in (i, i + 1):
                        taken[k] = {name: float(trace[name][k]) for name in SIGNALS}
            if i in taken:
                continue
            try:
                rho.append(monitor.update(time, **sample).robustness)
            except TraceError:
                continue
            taken[i] = _floats(sample)
            if query and i % query == 0:
                monitor.interval()
        rho.append(monitor.finish().robustness)
    if not taken:
        return
    order = sorted(taken)
    names = sorted(ast.signals_of(formula))  # (another signal's value is not read)
    kept = Trace(trace.times[order], {name: [taken[i][name] for i in order] for name in names})
    expected = reference.robustness_signal(formula, kept, until=until)
    assert_same_signal(np.concatenate(rho), expected, formula)


def test_a_caller_holding_the_method_from_before_the_first_sample_gets_the_same_verdicts():
    spec = parse("G[0, 2] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    update = monitor.update  # (bound before the compiled function replaces it)
    out = [update(float(t), x=v) for t, v in enumerate([3.0, 1.0, 2.0, 5.0, 4.0])]
    want = [plain.update(float(t), x=v) for t, v in enumerate([3.0, 1.0, 2.0, 5.0, 4.0])]
    assert [o.robustness.tolist() for o in out] == [w.robustness.tolist() for w in want]
    assert monitor._stepper is not None


def test_steady_state_verdict_builds_its_arrays_when_read():
    monitor = parse("G[0, 1] (x > 0)").online()
    outs = [monitor.update(float(t), x=float(t) + 1.0) for t in range(6)]
    single = outs[-1]
    assert isinstance(single, monitor_module._Single)
    assert len(single) == 1
    assert repr(single) == "Verdicts(times=array([3.]), robustness=array([4.]))"
    assert single.times.tolist() == [3.0]
    assert single.robustness.tolist() == [4.0]
    assert single.times is single.times  # (built once)


def test_kept_table_forgets_skips_grows_and_takes():
    kept = KeptSamples(("x", "y"), 1, limit=3)
    for k in range(5):
        kept.append(float(k), {"x": 10.0 + k, "y": -float(k)})
    assert kept.count == 5
    assert kept.due
    kept.forget(2, limit=4)  # samples 2, 3, 4 stay, moved to the front
    assert (kept.base, kept.count, kept.due) == (2, 3, False)
    kept.extend(np.array([5.0, 6.0]), {"x": np.array([15.0, 16.0]), "y": np.array([-5.0, -6.0])})
    times, chunk = kept.take(limit=3)
    assert times.tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]
    assert chunk["x"].tolist() == [12.0, 13.0, 14.0, 15.0, 16.0]
    assert chunk["y"].tolist() == [-2.0, -3.0, -4.0, -5.0, -6.0]
    assert (kept.base, kept.count) == (7, 0)
    kept.skip(3)
    assert kept.base == 10
    kept.forget(100, limit=3)  # (nothing kept: nothing to drop, the base stays)
    assert kept.base == 10


@pytest.mark.parametrize("streams", [1, 2])
def test_kept_table_of_a_batch_takes_streams_as_rows(streams):
    kept = KeptSamples(("x",), streams, limit=8, batched=True)
    kept.append(0.0, {"x": np.arange(1.0, 1.0 + streams)})
    kept.append(1.0, {"x": np.arange(3.0, 3.0 + streams)})
    times, chunk = kept.take(limit=8)
    assert times.tolist() == [0.0, 1.0]
    assert chunk["x"].tolist() == [[1.0, 3.0], [2.0, 4.0]][:streams]  # (B, K)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_number_kind_reaches_the_compiled_slots(kind):
    """One stream of one kind: the checked path runs for the first sample only."""
    spec = parse("G[0, 3] (x > 1 -> F[0, 2] (x < 5))")
    monitor = spec.online()
    converted = _counting(monitor, "_update_converted")
    values = [_as_kind(v, kind) for v in (3.0, 7.0, 2.0, 0.0, 9.0, 4.0, 1.0, 6.0)]
    out = [monitor.update(KINDS[kind](t), x=v) for t, v in enumerate(values)]
    out.append(monitor.finish())
    trace = Trace(np.arange(len(values), dtype=float), {"x": [float(v) for v in values]})
    expected = spec.robustness_signal(trace)
    np.testing.assert_array_equal(np.concatenate([o.robustness for o in out]), expected)
    assert len(converted) == 1
    assert monitor.last_time == 7.0


def test_streams_of_numpy_scalars_over_several_signals_in_any_order():
    spec = parse("(x < y) U[0, 2] (x + y > 3)")  # an arithmetic atom and a plain one
    monitor, plain = spec.online(), spec.online()
    rng = np.random.default_rng(4)
    for t, (x, y) in enumerate(rng.uniform(-2, 4, (50, 2))):
        got = monitor.update(np.float64(t), y=np.float32(y), x=np.float64(x))
        want = plain.update(float(t), x=float(x), y=float(np.float32(y)))
        np.testing.assert_array_equal(got.robustness, want.robustness)
    np.testing.assert_array_equal(monitor.finish().robustness, plain.finish().robustness)


def test_a_copied_monitor_makes_its_own_compiled_call():
    spec = parse("G[0, 3] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    for t in range(10):
        monitor.update(float(t), x=float(t % 4) - 1.0)
        plain.update(float(t), x=float(t % 4) - 1.0)
    twin = copy.deepcopy(monitor)
    for t in range(10, 30):
        value = float(t % 5) - 2.0
        want = plain.update(float(t), x=value).robustness
        for other in (monitor, twin):  # (each advances its own engine)
            np.testing.assert_array_equal(other.update(float(t), x=value).robustness, want)
    assert twin._stepper is not None
    assert twin._stepper.engine is not monitor._stepper.engine
    want = plain.finish().robustness
    for other in (monitor, twin):
        np.testing.assert_array_equal(other.finish().robustness, want)


def test_a_steady_verdict_nobody_holds_is_reused_and_a_held_one_never_changes():
    """The steady-state verdict object is reused only when the caller dropped it."""
    spec = parse("G[0, 2] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    values = [float(v) for v in np.random.default_rng(5).uniform(-1.0, 3.0, 60)]
    held, ids = {}, []
    for t, v in enumerate(values):
        verdict = monitor.update(float(t), x=v)
        want = plain.update(float(t), x=v)
        np.testing.assert_array_equal(verdict.robustness, want.robustness)
        if len(verdict):
            ids.append(id(verdict))
        if t % 7 == 0:  # kept (with its arrays read, or not)
            held[t] = (verdict, want.robustness.copy(), want.times.copy())
        del verdict  # (dropped: the next steady verdict may be this object)
    for verdict, robustness, times in held.values():
        np.testing.assert_array_equal(verdict.robustness, robustness)
        np.testing.assert_array_equal(verdict.times, times)
    assert len(set(ids)) < len(ids) / 2  # (mostly one object: reused)
    dropped = [monitor.update(float(t), x=1.0) for t in range(60, 70)]  # kept: all distinct
    assert len({id(d) for d in dropped}) == len(dropped)
    assert [d.times.tolist() for d in dropped] == [[float(t)] for t in range(57, 67)]


def test_a_steady_verdict_is_frozen_and_copies_as_verdicts():
    import dataclasses
    import pickle

    monitor = parse("G[0, 1] (x > 0)").online()
    out = [monitor.update(float(t), x=float(t) + 1.0) for t in range(5)]
    single = out[-1]
    assert isinstance(single, monitor_module._Single)
    for name in ("times", "robustness"):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(single, name, np.zeros(1))
        with pytest.raises(dataclasses.FrozenInstanceError):
            delattr(single, name)
    with pytest.raises(AttributeError):
        single.other = 1
    for twin in (copy.copy(single), copy.deepcopy(single), pickle.loads(pickle.dumps(single))):
        assert type(twin) is monitor_module.Verdicts
        assert (twin.times.tolist(), twin.robustness.tolist()) == ([2.0], [3.0])


@pytest.mark.parametrize("name", ["lambda", "slots", "signals", "last", "kind", "x"])
def test_any_signal_name_reaches_the_compiled_step(name):
    """Names that cannot be keyword parameters of the generated update are read from a dict."""
    spec = parse(f"G[0, 2] ({name} > 0 & y < 5)")
    monitor, plain = spec.online(), spec.online()
    plain._fast = None  # (the chunk engine alone)
    plain._lazy = False
    rng = np.random.default_rng(9)
    for t in range(30):
        sample = {name: float(rng.uniform(-1, 3)), "y": float(rng.uniform(0, 6)), "extra": "?"}
        got = monitor.update(float(t), **sample)
        want = plain.update(float(t), **sample)
        np.testing.assert_array_equal(got.robustness, want.robustness)
    assert monitor._stepper is not None
    with pytest.raises(TraceError, match="lacks signal 'y'"):
        monitor.update(30.0, **{name: 1.0})
    assert monitor.samples == 30
    np.testing.assert_array_equal(monitor.finish().robustness, plain.finish().robustness)


def test_keywords_the_spec_does_not_read_are_ignored_and_a_missing_one_is_named():
    spec = parse("G[0, 2] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    for t in range(10):
        got = monitor.update(float(t), x=float(t) - 3.0, y="anything", z=None)
        want = plain.update(float(t), x=float(t) - 3.0)
        np.testing.assert_array_equal(got.robustness, want.robustness)
    with pytest.raises(TraceError, match="lacks signal 'x'; did you mean 'xx'"):
        monitor.update(10.0, xx=1.0)
    with pytest.raises(TypeError):
        monitor.update(10.0, 1.0)  # (signals are keywords only, as the method's **signals)
    np.testing.assert_array_equal(monitor.finish().robustness, plain.finish().robustness)


@pytest.mark.parametrize("kind", ["float", "float64"])
def test_the_first_sample_sets_which_kind_is_tested_first(kind):
    """The generated update tests the kinds the stream started with first; others still pass."""
    spec = parse("G[0, 2] (x > 0 & y < 3)")
    monitor, plain = spec.online(), spec.online()
    first = KINDS[kind]
    monitor.update(first(0.0), x=first(1.0), y=2.0)
    plain.update(0.0, x=1.0, y=2.0)
    assert monitor._stepper.numpy_first == (kind == "float64", kind == "float64", False)
    converted = _counting(monitor, "_update_converted")
    for t in range(1, 12):  # (every kind, in any order: the same verdicts, all inline)
        make = (np.float64, float, np.float32, int)[t % 4]
        got = monitor.update(make(t), x=make(t % 3), y=make(1))
        want = plain.update(float(t), x=float(t % 3), y=1.0)
        np.testing.assert_array_equal(got.robustness, want.robustness)
    assert not converted


def test_a_monitor_without_past_operators_builds_its_chunk_engine_when_first_used():
    spec = parse("G[0, 2] (x > 0)")
    monitor = spec.online()
    for t in range(50):
        monitor.update(float(t), x=1.0)
    assert not monitor._built  # (50 samples, verdicts, forgetting: no chunk engine)
    assert monitor.interval().start == (1.0, 1.0)
    assert monitor._built
    assert parse("H[0, 2] (x > 0)").online()._built  # (past operators: from the start)


@pytest.mark.parametrize("name", ["\ufb01", "a b", "\u00e9t\u00e9"])
def test_signal_names_of_a_built_formula_that_are_not_ascii_identifiers(name):
    """A formula built in Python may name any signal: read from the dict, as the method does."""
    formula = ast.Always(ast.Predicate(">", ast.Signal(name), ast.Num(0.0)), ast.Interval(0.0, 2.0))
    monitor, plain = OnlineMonitor(formula), OnlineMonitor(formula)
    plain._fast = None  # (the chunk engine alone)
    plain._lazy = False
    for t in range(12):
        got = monitor.update(float(t), **{name: float(t % 4) - 1.0})
        want = plain.update(float(t), **{name: float(t % 4) - 1.0})
        np.testing.assert_array_equal(got.robustness, want.robustness)
    assert monitor._stepper is not None
