"""The per-sample update's C fast path (mtlfalsify/online/native_update.{py,c}).

Both sides of ``MTLFALSIFY_NATIVE`` are forced: ``on`` (the C ``Update`` bound as the
monitor's ``update``; skipped only where this machine has no C compiler to build it) and
``off`` (the generated Python update). On random formulas of the compiled fragment and random
streams, the C side's verdicts equal the reference engine's exactly, with rings growing, the
kept table filling and queries in between; every call it hands back to Python (other number
kinds, missing or extra signals, bad values, other argument shapes) behaves as on the
Python side, errors included; held verdicts never change; the C object is collected with
its monitor; building it fails cleanly (a located ConfigError where forced, the Python update
otherwise).
"""

from __future__ import annotations

import copy
import gc
import pickle
import sysconfig
import weakref

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mtlfalsify import Trace, machine, parse
from mtlfalsify.errors import ConfigError, TraceError
from mtlfalsify.online import OnlineMonitor, compiled, native_update
from mtlfalsify.online import monitor as monitor_module
from mtlfalsify.semantics import reference
from mtlfalsify.syntax import ast
from tests.online.test_compiled_atoms import FORMULAS, SIGNALS, _compiles, _traces
from tests.semantics.strategies import assert_same_signal


def _native_available() -> bool:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(native_update.NATIVE_VARIABLE, "auto")
        native_update.native_module.cache_clear()
        available = native_update.native_module() is not None
    native_update.native_module.cache_clear()
    return available


NATIVE = _native_available()


@pytest.fixture(params=["on", "off"])
def side(request, monkeypatch):
    """Force one side of the C update for the test (``on`` needs a C compiler)."""
    if request.param == "on" and not NATIVE:
        pytest.skip("no C compiler here to build the C update")
    monkeypatch.setenv(native_update.NATIVE_VARIABLE, request.param)
    native_update.native_module.cache_clear()
    yield request.param
    native_update.native_module.cache_clear()


def _bound(monitor: OnlineMonitor) -> str:
    """Which update the monitor has bound: ``on`` (C), ``off`` (Python), or the method."""
    update = monitor.__dict__.get("update")
    if update is None:
        return "method"
    return "on" if type(update).__name__ == "Update" else "off"


@pytest.mark.skipif(not NATIVE, reason="no C compiler here to build the C update")
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(formula=FORMULAS, trace=_traces(), data=st.data())
def test_c_update_equals_the_reference_engine(formula, trace, data):
    if not _compiles(formula):
        return
    numpy_scalars = data.draw(st.booleans())
    sync = data.draw(st.sampled_from([1, 3, 4096]))
    query = data.draw(st.sampled_from([0, 4]))  # RoSI: the chunk engine catches up
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(native_update.NATIVE_VARIABLE, "on")
        patch.setenv(machine.LIBM_VARIABLE, "numpy")  # (exact: test_scalar_expr.py)
        patch.setattr(monitor_module, "SYNC_BLOCK", sync)  # the kept table fills
        patch.setattr(compiled, "INITIAL_CAPACITY", 2)  # the rings grow
        native_update.native_module.cache_clear()
        try:
            monitor = OnlineMonitor(formula)
            taken, rho = [], []
            for i in range(len(trace)):
                time = float(trace.times[i])
                sample = {name: float(trace[name][i]) for name in SIGNALS}
                if numpy_scalars:
                    time = np.float64(time)
                    sample = {name: np.float64(value) for name, value in sample.items()}
                try:
                    rho.append(monitor.update(time, **sample).robustness)
                except TraceError:
                    continue
                taken.append(i)
                if query and i % query == 0:
                    monitor.interval()
            rho.append(monitor.finish().robustness)
        finally:
            native_update.native_module.cache_clear()
    if not taken:
        return
    names = sorted(ast.signals_of(formula))
    kept = Trace(trace.times[taken], {name: trace[name][taken] for name in names})
    expected = reference.robustness_signal(formula, kept)
    assert_same_signal(np.concatenate(rho), expected, formula)


def _stream(n: int, seed: int = 0) -> list[float]:
    return [float(v) for v in np.random.default_rng(seed).uniform(-1.0, 3.0, n)]


def test_the_forced_side_is_the_one_bound(side):
    monitor = parse("G[0, 2] (x > 0)").online()
    monitor.update(0.0, x=1.0)
    assert _bound(monitor) == side
    arithmetic = parse("G[0, 2] (x * x > 0.5)").online()  # (atoms computed in Python first)
    arithmetic.update(0.0, x=1.0)
    assert _bound(arithmetic) == "off"


def test_long_streams_give_the_same_verdicts_on_both_sides(side):
    """Rings grow and the kept table fills and is forgotten many times over."""
    spec = parse("G[0, 50] (x > 0 | F[0, 7] (y < 1))")
    monitor, chunked = spec.online(), spec.online()
    xs, ys = _stream(3000, 1), _stream(3000, 2)
    out = [monitor.update(float(t), x=x, y=y) for t, (x, y) in enumerate(zip(xs, ys, strict=True))]
    out.append(monitor.finish())
    times = np.arange(3000.0)
    want = [chunked.update_many(times, {"x": xs, "y": ys}), chunked.finish()]
    np.testing.assert_array_equal(
        np.concatenate([o.times for o in out]), np.concatenate([w.times for w in want])
    )
    np.testing.assert_array_equal(
        np.concatenate([o.robustness for o in out]), np.concatenate([w.robustness for w in want])
    )
    assert _bound(monitor) == "method"  # (finished: the method again)


def test_queries_between_samples_deliver_their_verdicts_in_order(side):
    spec = parse("G[0, 3] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    plain._fast = None  # (the chunk engine alone)
    got, want = [], []
    for t, x in enumerate(_stream(80, 3)):
        got.append(monitor.update(float(t), x=x))
        want.append(plain.update(float(t), x=x))
        if t % 9 == 0:
            monitor.interval()
            monitor.status()
    got.append(monitor.finish())
    want.append(plain.finish())
    for name in ("times", "robustness"):
        np.testing.assert_array_equal(
            np.concatenate([getattr(g, name) for g in got]),
            np.concatenate([getattr(w, name) for w in want]),
        )


@pytest.mark.parametrize(
    "value",
    [np.float32(0.5), np.int64(2), 3, np.float16(-1.5), np.uint8(7)],
    ids=["float32", "int64", "int", "float16", "uint8"],
)
def test_other_number_kinds_give_the_verdicts_of_their_floats(side, value):
    spec = parse("G[0, 1] (x > 0)")
    monitor, floats = spec.online(), spec.online()
    for t in range(6):
        mixed = value if t % 2 else 1.0 + t
        got = monitor.update(float(t), x=mixed)
        want = floats.update(float(t), x=float(np.float64(mixed)))
        np.testing.assert_array_equal(got.times, want.times)
        np.testing.assert_array_equal(got.robustness, want.robustness)
    assert _bound(monitor) == side


@pytest.mark.parametrize(
    "call",
    [
        lambda m: m.update(5.0),  # a missing signal
        lambda m: m.update(5.0, x=float("nan")),
        lambda m: m.update(5.0, x=True),
        lambda m: m.update(5.0, x="1.0"),
        lambda m: m.update(3.0, x=1.0),  # a time not after the last
        lambda m: m.update(float("inf"), x=1.0),
    ],
    ids=["missing", "nan", "bool", "str", "time-back", "time-inf"],
)
def test_bad_samples_raise_the_python_sides_located_error_and_take_nothing(side, call):
    spec = parse("G[0, 2] (x > 0)")
    errors = []
    for native in ("on", "off") if NATIVE else ("off",):
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv(native_update.NATIVE_VARIABLE, native)
            native_update.native_module.cache_clear()
            monitor = spec.online()
            for t in range(5):
                monitor.update(float(t), x=1.0 + t)
            with pytest.raises(TraceError) as raised:
                call(monitor)
            errors.append(str(raised.value))
            assert monitor.last_time == 4.0  # (nothing taken)
            assert monitor.update(6.0, x=2.0).times.tolist() == [2.0, 3.0]  # (and it goes on)
    native_update.native_module.cache_clear()
    assert len(set(errors)) == 1, errors


def test_a_signal_named_time_keeps_the_python_updates_type_error(side):
    monitor = parse("G[0, 1] (x > 0 & time > 0)").online()
    for call in range(2):  # (the method's error, then the same from whatever is bound)
        with pytest.raises(TypeError, match="multiple values for argument 'time'"):
            monitor.update(float(call), x=1.0, time=1.0)
    assert _bound(monitor) in ("method", "off")


def test_extra_keywords_are_ignored_and_built_keywords_are_found(side):
    spec = parse("G[0, 1] (x > y)")
    monitor, plain = spec.online(), spec.online()
    for t in range(8):
        key = "".join(["x"])  # (a keyword built at run time: maybe not the interned one)
        got = monitor.update(float(t), **{key: float(t), "unused": "anything"}, y=0.5)
        want = plain.update(float(t), x=float(t), y=0.5)
        np.testing.assert_array_equal(got.robustness, want.robustness)
    got = monitor.update(time=8.0, x=9.0, y=0.5)  # (the time by keyword)
    want = plain.update(time=8.0, x=9.0, y=0.5)
    np.testing.assert_array_equal(got.robustness, want.robustness)
    with pytest.raises(TypeError):
        monitor.update(9.0, 1.0)  # (signals are keywords, as on the method)


def test_a_held_verdict_never_changes_and_a_dropped_one_is_reused(side):
    spec = parse("G[0, 2] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    held, ids = [], []
    for t, x in enumerate(_stream(60, 5)):
        verdict = monitor.update(float(t), x=x)
        want = plain.update(float(t), x=x)
        if len(verdict):
            ids.append(id(verdict))
        if t % 7 == 0:
            held.append((verdict, want.robustness.copy(), want.times.copy()))
        del verdict
    for verdict, robustness, times in held:
        np.testing.assert_array_equal(verdict.robustness, robustness)
        np.testing.assert_array_equal(verdict.times, times)
    assert len(set(ids)) < len(ids) / 2  # (mostly one object: reused)
    assert isinstance(monitor.update(60.0, x=1.0), monitor_module._Single)


def test_a_monitor_with_the_c_update_is_collected(side):
    monitor = parse("G[0, 2] (x > 0)").online()
    for t in range(10):
        monitor.update(float(t), x=1.0)
    alive = weakref.ref(monitor)
    del monitor
    gc.collect()
    assert alive() is None


def test_copies_and_pickles_make_their_own_update(side):
    spec = parse("G[0, 3] (x > 0)")
    monitor, plain = spec.online(), spec.online()
    for t, x in enumerate(_stream(10, 6)):
        monitor.update(float(t), x=x)
        plain.update(float(t), x=x)
    twins = [copy.deepcopy(monitor), pickle.loads(pickle.dumps(monitor))]
    for t, x in enumerate(_stream(20, 7), start=10):
        want = plain.update(float(t), x=x).robustness
        for other in (monitor, *twins):
            np.testing.assert_array_equal(other.update(float(t), x=x).robustness, want)
    for twin in twins:
        assert _bound(twin) == side
        assert twin.__dict__["update"] is not monitor.__dict__["update"]


def test_the_c_update_stands_for_the_python_update():
    if not NATIVE:
        pytest.skip("no C compiler here to build the C update")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(native_update.NATIVE_VARIABLE, "on")
        native_update.native_module.cache_clear()
        monitor = parse("G[0, 2] (x > 0)").online()
        monitor.update(0.0, x=1.0)
    native_update.native_module.cache_clear()
    wrapped = monitor.update.__wrapped__
    assert callable(wrapped)
    assert wrapped.__doc__ == OnlineMonitor.update.__doc__


def test_a_bad_native_setting_is_a_config_error(monkeypatch):
    monkeypatch.setenv(native_update.NATIVE_VARIABLE, "maybe")
    native_update.native_module.cache_clear()
    try:
        with pytest.raises(ConfigError, match="MTLFALSIFY_NATIVE='maybe'"):
            native_update.native_module()
    finally:
        native_update.native_module.cache_clear()


def _no_compiler(monkeypatch, tmp_path):
    """An empty cache and a compiler that does not exist."""
    monkeypatch.setenv(native_update.CACHE_VARIABLE, str(tmp_path / "cache"))
    real = sysconfig.get_config_var
    monkeypatch.setattr(
        sysconfig,
        "get_config_var",
        lambda name: str(tmp_path / "no-such-cc") if name == "CC" else real(name),
    )
    native_update.native_module.cache_clear()


def test_without_a_compiler_the_python_update_runs_unless_forced(monkeypatch, tmp_path):
    _no_compiler(monkeypatch, tmp_path)
    try:
        monkeypatch.setenv(native_update.NATIVE_VARIABLE, "auto")
        assert native_update.native_module() is None
        monitor = parse("G[0, 1] (x > 0)").online()
        out = [monitor.update(float(t), x=float(t)) for t in range(4)]
        assert _bound(monitor) == "off"
        assert out[-1].robustness.tolist() == [1.0]
        monkeypatch.setenv(native_update.NATIVE_VARIABLE, "on")
        native_update.native_module.cache_clear()
        with pytest.raises(ConfigError, match="MTLFALSIFY_NATIVE=on: the C update cannot be"):
            native_update.native_module()
        assert not list((tmp_path / "cache").glob("*"))  # (no partial file left behind)
    finally:
        native_update.native_module.cache_clear()


@pytest.mark.skipif(not NATIVE, reason="no C compiler here to build the C update")
def test_the_module_is_compiled_once_into_the_cache_and_loaded_from_it(monkeypatch, tmp_path):
    monkeypatch.setenv(native_update.CACHE_VARIABLE, str(tmp_path))
    monkeypatch.setenv(native_update.NATIVE_VARIABLE, "on")
    native_update.native_module.cache_clear()
    compiled_into = []
    compile_ = native_update._compile
    monkeypatch.setattr(
        native_update, "_compile", lambda s, t: (compiled_into.append(t), compile_(s, t))
    )
    try:
        assert native_update.native_module() is not None
        native_update.native_module.cache_clear()
        assert native_update.native_module() is not None  # (from the cache: no compile)
        assert len(compiled_into) == 1
        assert [p.name for p in tmp_path.iterdir()] == [compiled_into[0].name]
    finally:
        native_update.native_module.cache_clear()
