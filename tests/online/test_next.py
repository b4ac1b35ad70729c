"""``next`` online (issue 27): final when the next sample arrives, in every engine path.

The value of ``next(phi)`` at sample i is ``phi`` at sample i + 1, ``+inf`` at the last sample
(rtamt's weak ``next``; offline: :func:`mtlfalsify.semantics.robustness.shifted`). Online it is
final as soon as ``phi`` at i + 1 is final, and the last sample's at :meth:`finish`. The
verdicts equal the offline engine's bit for bit (the hypothesis tests of
``test_differential.py`` draw ``next`` too); here: the timing of each verdict, per engine
path (compiled, per-sample Python nodes, batched, chunk engine), the delay (the horizon rule
of :func:`mtlfalsify.semantics.plan.horizon_of`) and that it is sound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, parse
from mtlfalsify.online import OnlineMonitor, compiled, fast
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, compile_formula
from tests.semantics.strategies import assert_same_signal, traces_and_formulas

TIMES = [0.0, 1.0, 1.5, 4.0, 4.5, 5.0, 8.0]
X = [1.0, -2.0, 3.0, -1.0, 2.0, 0.5, -3.0]
Y = [0.5, 1.0, -1.0, 2.0, -2.0, 1.5, 1.0]
TRACE = Trace(TIMES, {"x": X, "y": Y})
#: Past the windows' endpoint tolerance (1e-9): "a sample later than t + delay".
SLACK = 1e-6

#: Each engine path of the monitor, forced: how to build it, and the engine it must run.
PATHS = {
    "compiled": ({}, compiled.CompiledEngine),
    "python nodes": ({"python_nodes": True}, fast.Engine),
    "batched": ({"batch": 2}, fast.Engine),
    "chunk": ({"block": 3}, type(None)),
    "boolean": ({"boolean": True}, type(None)),
}


def _monitor(text: str, path: str, until: str = "strict") -> OnlineMonitor:
    options, engine = PATHS[path]
    options = dict(options)
    with pytest.MonkeyPatch.context() as patch:
        if options.pop("python_nodes", False):
            patch.setattr(compiled, "build", lambda formula, until: None)
        monitor = OnlineMonitor(parse(f"spec s = {text}").formula, until=until, **options)
    assert isinstance(monitor._fast, engine), path
    return monitor


def _sample(monitor: OnlineMonitor, i: int) -> dict:
    values = {"x": X[i], "y": Y[i]}
    if monitor.batch is not None:
        return {name: np.full(monitor.batch, value) for name, value in values.items()}
    return values


@pytest.mark.parametrize("path", sorted(PATHS))
def test_next_is_final_when_the_next_sample_arrives(path):
    monitor = _monitor("next(x > 0)", path)
    assert monitor.delay == 0.0
    assert len(monitor.update(TIMES[0], **_sample(monitor, 0))) == 0  # sample 1 not here yet
    for i in range(1, len(TIMES)):
        out = monitor.update(TIMES[i], **_sample(monitor, i))
        if path == "chunk":  # (block 3: evaluated three samples at a time)
            continue
        assert list(out.times) == [TIMES[i - 1]]
        value = np.atleast_1d(out.robustness)[..., 0]
        expected = (1.0 if X[i] > 0 else -1.0) if path == "boolean" else X[i]
        assert (value == expected).all()
    last = monitor.finish()
    assert last.times[-1] == TIMES[-1]
    assert (
        np.atleast_1d(last.robustness)[..., -1] == (1.0 if path == "boolean" else math.inf)
    ).all()


#: ``next`` composed with time-bounded operators, and nested; the delay of each.
COMPOSED = [
    ("F[0, 3] next(x > 0)", 3.0),
    ("G[0, 2] (next(x > 0) | y > 0)", 2.0),
    ("next(G[0, 2] (x > 0))", math.inf),
    ("next(next(x > 0))", math.inf),
    ("next(next(next(x > 0)) & y > 0)", math.inf),
    ("next(x > 0) U[0, 3] next(y > 0)", 3.0),
    ("H[0, 2] next(x > 0) -> next(prev(y > 0))", 0.0),
    ("next(rise(x > 0)) | fall(next(y > 0))", 0.0),  # (rise, fall: the past only)
    ("O next(x > 0) & H[0, 4] (y > 0 | next(x > 1))", 0.0),
    ("F[0, 1] next(F[0, 2] (y > 0))", math.inf),
]


@pytest.mark.parametrize(("text", "delay"), COMPOSED)
@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("until", UNTIL_VARIANTS)
def test_next_composed_equals_offline_exactly(text, delay, path, until):
    formula = parse(f"spec s = {text}").formula
    if path in ("compiled", "python nodes") and ("H[" in text or "O " in text):
        path = "batched"  # (past operators: the compiled engine hands over; batched runs them)
    monitor = _monitor(text, path, until)
    assert monitor.delay == delay
    offline = compile_formula(formula, until=until)
    expected = offline.satisfaction_signal(TRACE) if path == "boolean" else None
    if expected is None:
        expected = offline.robustness_signal(TRACE)
    else:
        expected = np.where(expected, 1.0, -1.0)
    times, values = [], []
    for i, t in enumerate(TIMES):
        out = monitor.update(t, **_sample(monitor, i))
        times.append(out.times)
        values.append(np.atleast_2d(out.robustness))
        if delay < math.inf and path != "chunk":  # the delay is sound: t_j + delay < t final
            returned = np.concatenate(times)
            due = [s for s in TIMES[: i + 1] if s + delay < t - SLACK]
            assert set(due) <= set(returned.tolist()), (t, due, returned)
    out = monitor.finish()
    times.append(out.times)
    values.append(np.atleast_2d(out.robustness))
    np.testing.assert_array_equal(np.concatenate(times), TIMES)
    actual = np.concatenate(values, axis=-1)
    assert_same_signal(actual, np.broadcast_to(expected, actual.shape), formula)


@pytest.mark.parametrize("text", [text for text, _ in COMPOSED])
def test_next_in_update_many_chunks(text):
    formula = parse(f"spec s = {text}").formula
    expected = compile_formula(formula).robustness_signal(TRACE)
    monitor = OnlineMonitor(formula)
    parts = [monitor.update_many(TRACE.times[:3], {"x": X[:3], "y": Y[:3]}).robustness]
    parts.append(monitor.update_many(TRACE.times[3:], {"x": X[3:], "y": Y[3:]}).robustness)
    parts.append(monitor.finish().robustness)
    assert_same_signal(np.concatenate(parts), expected, formula)


def test_the_rosi_of_a_pending_next_is_unbounded_until_the_sample_arrives():
    monitor = OnlineMonitor(parse("spec s = next(x > 0) & y > 0").formula)
    monitor.update(0.0, x=1.0, y=2.0)
    bounds = monitor.interval()
    assert (bounds.lo[0], bounds.hi[0]) == (-math.inf, 2.0)  # next: any value, or +inf
    monitor.update(1.0, x=-3.0, y=5.0)
    bounds = monitor.interval()
    assert list(bounds.times) == [1.0]  # sample 0 is final (-3)
    assert bounds.start == (-3.0, -3.0)
    assert monitor.finish().robustness.tolist() == [5.0]  # the weak next: +inf & 5


@settings(max_examples=60, deadline=None)
@given(case=traces_and_formulas(), data=st.data())
def test_the_delay_is_sound_for_random_formulas(case, data):
    """Every verdict at t has come once a sample later than ``t + delay`` has arrived."""
    trace, formula = case
    monitor = OnlineMonitor(formula, batch=trace.batch_size)
    if monitor.delay == math.inf:
        return
    returned: list[float] = []
    for i, t in enumerate(trace.times.tolist()):
        out = monitor.update(t, **{name: trace[name][..., i] for name in trace.names})
        returned.extend(out.times.tolist())
        due = [s for s in trace.times[: i + 1].tolist() if s + monitor.delay < t - SLACK]
        assert returned[: len(due)] == due, formula
