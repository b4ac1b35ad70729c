"""OnlineMonitor's API: hand-computed streams, delay, finality, errors, memory, status."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mtlfalsify
from mtlfalsify import MtlError, OnlineMonitor, Trace, TraceError, parse
from mtlfalsify.online import monitor as monitor_module
from mtlfalsify.online.monitor import Verdicts


def _stream(monitor, times, **signals):
    got = [monitor.update(t, **{k: v[i] for k, v in signals.items()}) for i, t in enumerate(times)]
    return got, monitor.finish()


def test_hand_computed_bounded_always():
    # G[0,2] x > 0 on x = 3, 1, 2, 5 at t = 0..3: rho_0 = 1 is final at t = 3, the first
    # sample past its window; the rest truncate at the end: [min(1,2,5), min(2,5), 5]
    monitor = parse("G[0, 2] (x > 0)").online()
    got, rest = _stream(monitor, [0.0, 1.0, 2.0, 3.0], x=[3.0, 1.0, 2.0, 5.0])
    assert [len(v) for v in got] == [0, 0, 0, 1]
    assert got[3].times.tolist() == [0.0]
    assert got[3].robustness.tolist() == [1.0]
    assert rest.times.tolist() == [1.0, 2.0, 3.0]
    assert rest.robustness.tolist() == [1.0, 2.0, 5.0]


@pytest.mark.parametrize(
    ("text", "delay"),
    [
        ("G[0,1000] (x > 0)", 1000.0),
        ("G[0,1000] (x > 0.5 -> F[0,100] (x < 0))", 1100.0),
        ("(x < 0.5) U[0,1000] (x < 0)", 1000.0),
        ("H[0, 5] (x > 0) & O (x < 3)", 0.0),
        ("F[0, 2] H[0, 5] (x > 0)", 2.0),
        ("G (x > 0)", math.inf),
    ],
)
def test_delay_is_the_future_horizon(text, delay):
    assert parse(text).online().delay == delay


def test_past_operators_are_final_at_once():
    monitor = parse("H[0, 2] (x > 0) | (x > 5) S (x < 0)").online()
    for t, x in enumerate([1.0, -2.0, 3.0, 7.0]):
        out = monitor.update(float(t), x=x)
        assert out.times.tolist() == [float(t)]
    assert len(monitor.finish()) == 0


def test_unbounded_future_is_final_only_at_finish_with_bounds_before():
    monitor = parse("G (x > 0)").online()
    for t, x in enumerate([4.0, 2.0, 3.0]):
        assert len(monitor.update(float(t), x=x)) == 0
    bounds = monitor.interval()
    assert bounds.lo.tolist() == [-math.inf] * 3
    assert bounds.hi.tolist() == [2.0, 2.0, 3.0]
    assert bounds.start == (-math.inf, 2.0)
    assert monitor.status() == "open"
    monitor.update(3.0, x=-1.0)
    assert monitor.status() == "violated"  # certain before the end
    assert monitor.finish().robustness.tolist() == [-1.0, -1.0, -1.0, -1.0]
    assert monitor.status() == "violated"


def test_eventually_is_satisfied_eagerly():
    monitor = parse("F[0, 10] (x > 0)").online()
    monitor.update(0.0, x=-1.0)
    assert monitor.status() == "open"
    monitor.update(1.0, x=2.0)
    assert monitor.status() == "satisfied"


def test_batch_of_streams_in_lockstep():
    spec = parse("G[0, 1] (x > y)")
    monitor = spec.online(batch=3)
    x = np.array([[1.0, 2.0, 3.0], [0.0, -1.0, 5.0], [2.0, 2.0, 2.0]])
    y = np.zeros(3)
    outs = [monitor.update(float(t), x=x[:, t], y=y) for t in range(3)]
    rest = monitor.finish()
    rho = np.concatenate([o.robustness for o in outs] + [rest.robustness], axis=1)
    expected = spec.robustness_signal(Trace([0.0, 1.0, 2.0], {"x": x, "y": np.zeros((3, 3))}))
    np.testing.assert_array_equal(rho, expected)
    assert monitor.status().tolist() == ["satisfied", "violated", "satisfied"]


def _offline_equals(spec, monitor_outputs, times, x):
    rho = np.concatenate([o.robustness for o in monitor_outputs])
    np.testing.assert_array_equal(rho, spec.robustness_signal(Trace(times, {"x": x})))


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"time": 1.0, "x": 1.0}, "not after the previous sample"),
        ({"time": 0.5, "x": 1.0}, "not after the previous sample"),
        ({"time": math.nan, "x": 1.0}, "not finite"),
        ({"time": math.inf, "x": 1.0}, "not finite"),
        ({"time": 2.0, "x": math.nan}, "not finite"),
        ({"time": 2.0, "xx": 1.0}, "lacks signal 'x'; did you mean 'xx'?"),
        ({"time": 2.0, "x": -4.0}, "sqrt"),
    ],
)
@pytest.mark.parametrize("block", [1, 4])
def test_bad_sample_is_a_clear_error_and_changes_nothing(bad, message, block):
    spec = parse("F[0, 1] (sqrt(x + 3) > 1)")
    monitor = spec.online(block=block)
    outputs = [monitor.update(0.0, x=1.0), monitor.update(1.0, x=-1.0)]
    bad = dict(bad)
    time = bad.pop("time")

    def feed_bad_sample():
        monitor.update(time, **bad)
        monitor.interval()  # staged: a bad value of the arithmetic surfaces at evaluation

    with pytest.raises(TraceError, match=message) as info:
        feed_bad_sample()
    assert isinstance(info.value, MtlError)
    if "sqrt" in message:
        assert "sample 2" in str(info.value)  # counted over the stream, not the chunk
    outputs += [monitor.update(2.0, x=2.0), monitor.update_many([3.0, 4.0], {"x": [0.0, 5.0]})]
    outputs.append(monitor.finish())
    _offline_equals(spec, outputs, [0.0, 1.0, 2.0, 3.0, 4.0], np.array([1.0, -1.0, 2.0, 0.0, 5.0]))


def test_bad_chunk_is_rejected_whole():
    spec = parse("G[0, 1] (x > 0)")
    monitor = spec.online()
    with pytest.raises(TraceError, match="strictly increasing"):
        monitor.update_many([0.0, 1.0, 1.0], {"x": [1.0, 2.0, 3.0]})
    with pytest.raises(TraceError, match="shape"):
        monitor.update_many([0.0, 1.0], {"x": [1.0, 2.0, 3.0]})
    assert monitor.samples == 0
    outputs = [monitor.update_many([0.0, 1.0], {"x": [1.0, 2.0]}), monitor.finish()]
    _offline_equals(spec, outputs, [0.0, 1.0], np.array([1.0, 2.0]))
    with pytest.raises(TraceError, match="finished"):
        monitor.update(2.0, x=1.0)


@pytest.mark.parametrize("text", ["G[0, 1] (x > 0)", "H[0, 1] (x > 0)"])
@pytest.mark.parametrize("batch", [None, 2])
def test_fast_path_refuses_samples_after_finish(text, batch):
    monitor = parse(text).online(batch=batch)
    value = 1.0 if batch is None else np.ones(2)
    monitor.update(0.0, x=value)
    monitor.finish()
    with pytest.raises(TraceError, match="finished"):
        monitor.update(1.0, x=value)
    assert (np.atleast_1d(monitor.status()) == "satisfied").all()


def test_memory_is_bounded_by_the_window():
    # 10^5 samples in chunks; every buffer stays O(window), whatever the stream length
    spec = parse("G[0, 50] (x > 0 -> F[0, 5] (y < 0)) & H (x < 10) & (x > 0) S (y > -5)")
    monitor = spec.online()
    rng = np.random.default_rng(3)
    n = 100_000
    for first in range(0, n, 2_000):
        times = np.arange(first, first + 2_000, dtype=np.float64)
        monitor.update_many(times, {"x": rng.normal(size=2_000), "y": rng.normal(size=2_000)})
    columns = [node.values for node in monitor._nodes] + [monitor._stream.times]
    assert max(c._data.shape[1] for c in columns) < 10_000
    assert max(c.stop - c.start for c in columns) < 2_100


@pytest.mark.parametrize("chunk", [1, 2_000])
def test_compiled_engine_memory_is_bounded_by_the_window(chunk):
    # 10^5 samples one at a time or in chunks: rings and kept samples stay O(window + chunk)
    monitor = parse("G[0, 50] (x > 0 -> F[0, 5] (y < 0)) & (x > 0) U[0, 20] (y > -5)").online()
    rng = np.random.default_rng(3)
    n = 100_000 if chunk > 1 else 20_000
    x, y = rng.normal(size=n), rng.normal(size=n)
    for first in range(0, n, chunk):
        if chunk == 1:
            monitor.update(float(first), x=float(x[first]), y=float(y[first]))
        else:
            times = np.arange(first, first + chunk, dtype=np.float64)
            monitor.update_many(
                times, {"x": x[first : first + chunk], "y": y[first : first + chunk]}
            )
    assert monitor._fast.rings.shape[1] <= 4_096
    assert monitor._kept.count <= chunk + 4_096 + 60
    assert monitor._kept.table.shape[0] <= 2 * (chunk + 4_096 + 60)


def test_spec_online_uses_the_spec_until_unless_given_and_is_exported():
    spec = parse("(x > 0) U[0, 2] (x > 1)", until="non-strict")
    assert spec.online().until == "non-strict"
    assert spec.online(until="inclusive").until == "inclusive"
    assert isinstance(spec.online(), mtlfalsify.OnlineMonitor)
    with pytest.raises(mtlfalsify.ConfigError):
        spec.online(until="weak")


def test_fast_path_rejects_a_bad_sample_and_stays_on():
    spec = parse("G[0, 2] (x > 0) & (y - x > -5)")
    monitor = spec.online()
    xs, ys = [3.0, 1.0, 2.0, 5.0, 4.0], [1.0, 2.0, 0.0, 1.0, 3.0]
    got = [monitor.update(0.0, x=xs[0], y=ys[0])]
    for bad in (
        {"x": math.nan, "y": 1.0},
        {"x": 1.0},
        {"x": 1e308, "y": -1e308},
        {"x": "one", "y": 1.0},
        {"x": [1.0, 2.0], "y": 1.0},
    ):
        with pytest.raises(TraceError):
            monitor.update(1.0, **bad)
    with pytest.raises(TraceError, match="not after"):
        monitor.update(0.0, x=1.0, y=1.0)
    assert monitor._fast is not None
    assert monitor.samples == 1
    got += [monitor.update(float(t), x=xs[t], y=ys[t]) for t in range(1, 5)]
    got.append(monitor.finish())
    expected = spec.robustness_signal(Trace(np.arange(5.0), {"x": xs, "y": ys}))
    assert np.concatenate([g.robustness for g in got]).tolist() == expected.tolist()


def test_fast_batch_path_copies_the_callers_arrays():
    spec = parse("G[0, 1] (x > 0)")
    monitor = spec.online(batch=2)
    buffer = np.empty(2)
    x = np.array([[1.0, 2.0, 3.0, 4.0], [-1.0, 0.5, 2.0, 1.0]])
    got = []
    for t in range(4):
        buffer[:] = x[:, t]  # one buffer, rewritten every sample
        got.append(monitor.update(float(t), x=buffer).robustness)
    got.append(monitor.finish().robustness)
    expected = spec.robustness_signal(Trace(np.arange(4.0), {"x": x}))
    np.testing.assert_array_equal(np.concatenate(got, axis=1), expected)


@pytest.mark.parametrize("batch", [None, 2])
def test_fast_path_signal_free_and_two_signal_predicates(batch):
    spec = parse("G[0, 1] ((0 < 1) & (x > y)) | (2 >= x) | (x == y)")
    x = np.array([[1.0, 2.0, 3.0, 4.0], [-1.0, 0.5, 2.0, 1.0]])
    y = x[::-1] * 0.5
    if batch is None:
        x, y = x[0], y[0]
    monitor = spec.online(batch=batch)
    got = [monitor.update(float(t), x=x[..., t].copy(), y=y[..., t].copy()) for t in range(4)]
    got.append(monitor.finish())
    expected = spec.robustness_signal(Trace(np.arange(4.0), {"x": x, "y": y}))
    np.testing.assert_array_equal(np.concatenate([g.robustness for g in got], axis=-1), expected)


@pytest.mark.parametrize("block", [1, 3])
@pytest.mark.parametrize("text", ["G[0, 1] (x > 0)", "(x > 0) S (x < 1)"])
def test_a_value_or_time_that_is_not_a_number_is_a_trace_error(block, text):
    monitor = parse(text).online(block=block)
    with pytest.raises(TraceError, match="not a number"):
        monitor.update(0.0, x="one")
    with pytest.raises(TraceError, match="not a number"):
        monitor.update("noon", x=1.0)
    assert monitor.samples == 0


def test_a_per_sample_verdict_reads_as_verdicts():
    """The per-sample path's lone verdict builds its arrays when read, as Verdicts would."""
    monitor = parse("G[0, 1] (x > 0)").online()
    out = [monitor.update(float(t), x=v) for t, v in enumerate([2.0, 3.0, 1.0, 4.0])]
    one = out[-1]
    assert isinstance(one, Verdicts)
    assert len(one) == 1
    assert one.robustness is one.robustness  # built once
    np.testing.assert_array_equal(one.times, [1.0])
    np.testing.assert_array_equal(one.robustness, [1.0])
    assert repr(one) == "Verdicts(times=array([1.]), robustness=array([1.]))"


@pytest.mark.parametrize("text", ["G[0, 2] (x > 0)", "x > 0", "H[0, 2] (x > 0)"])
def test_samples_and_last_time_count_every_path(text, monkeypatch):
    """Per-sample, chunked, then queried: kept samples forgotten or synced, counts hold."""
    monkeypatch.setattr(monitor_module, "SYNC_BLOCK", 3)
    monitor = parse(text).online()
    for i in range(10):
        monitor.update(float(i), x=1.0)
    monitor.update_many(np.arange(10.0, 20.0), {"x": np.ones(10)})
    monitor.update(20.0, x=1.0)
    assert (monitor.samples, monitor.last_time) == (21, 20.0)
    monitor.interval()
    monitor.update_many(np.arange(21.0, 25.0), {"x": np.ones(4)})
    assert (monitor.samples, monitor.last_time) == (25, 24.0)


@pytest.mark.parametrize(
    ("times", "x", "message"),
    [
        ([2.0, 3.0], [1.0, np.nan], "not finite"),
        ([2.0, np.inf], [1.0, 1.0], "not finite"),
        ([1.0, 3.0], [1.0, 1.0], "not after the previous"),
        ([2.0, 3.0], ["a", 1.0], "values are strings; expected ints or floats"),
        ([2.0, 3.0], None, "lacks signal 'x'"),
    ],
)
def test_compiled_chunk_validation_is_the_chunk_engines(times, x, message):
    """A bad chunk on the compiled engine: the located error, nothing taken."""
    spec = parse("G[0, 1] (x > 0)")
    monitor = spec.online()
    first = monitor.update_many([0.0, 1.0], {"x": [1.0, 2.0]})
    with pytest.raises(TraceError, match=message):
        monitor.update_many(times, {} if x is None else {"x": x})
    assert monitor.samples == 2
    outputs = [first, monitor.update_many([2.0, 3.0], {"x": [3.0, 4.0]}), monitor.finish()]
    _offline_equals(spec, outputs, [0.0, 1.0, 2.0, 3.0], np.array([1.0, 2.0, 3.0, 4.0]))


@pytest.mark.parametrize("block", [1, 3])
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("G[5, 6] (x > 0)", [1.0, 1.0, 1.0]),  # every window empty: G holds
        ("F[5, 6] (x > 0)", [-1.0, -1.0, -1.0]),  # F fails
        ("true & (x > 1)", [-1.0, 1.0, -1.0]),
        ("(x > 0) U[4, 5] (x > 0)", [-1.0, -1.0, -1.0]),
        ("H[1, 2] (x < 0)", [1.0, -1.0, -1.0]),  # empty at the first sample: holds
    ],
)
def test_boolean_mode_is_plus_or_minus_one_for_empty_windows(text, block, expected):
    """Boolean mode codes verdicts +1 / -1 as docs/semantics.md says, never +-inf."""
    spec = parse(text)
    monitor = OnlineMonitor(spec.formula, boolean=True, block=block)
    x = [1.0, 2.0, 0.5]
    got = [monitor.update(float(t), x=v) for t, v in enumerate(x)]
    bounds = monitor.interval()
    assert set(np.concatenate([bounds.lo, bounds.hi]).tolist()) <= {-1.0, 1.0}
    assert bounds.start[0] in (-1.0, 1.0)
    assert bounds.start[1] in (-1.0, 1.0)
    got.append(monitor.finish())
    values = np.concatenate([g.robustness for g in got])
    assert values.tolist() == expected
    offline = spec.satisfaction_signal(Trace([0.0, 1.0, 2.0], {"x": x}))
    assert values.tolist() == np.where(offline, 1.0, -1.0).tolist()
