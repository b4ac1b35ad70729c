import math

import numpy as np
import pytest

from mtlfalsify.errors import ConfigError
from mtlfalsify.systems import ChasingCars, load_system

TIMES = np.linspace(0.0, 100.0, 1001)


def simulate(throttle, brake, system=None, times=TIMES):
    throttle = np.broadcast_to(
        np.atleast_2d(throttle), (np.atleast_2d(throttle).shape[0], times.size)
    )
    brake = np.broadcast_to(np.atleast_2d(brake), throttle.shape)
    return (system or ChasingCars()).simulate({}, {"throttle": throttle, "brake": brake}, times)


def test_zero_input_nothing_moves():
    trace = simulate(0.0, 0.0)
    for i in range(1, 6):
        np.testing.assert_array_equal(trace[f"y{i}"][0], 10.0 * (i - 1))
        np.testing.assert_array_equal(trace[f"v{i}"][0], 0.0)


@pytest.mark.parametrize(("u", "b"), [(0.7, 0.0), (1.0, 0.3), (0.2, 1.0), (0.5, 1e-6)])
def test_car1_closed_form(u, b):
    # v1' = -u - b v1, v1(0) = 0  =>  v1 = -(u/b)(1 - e^{-bt}),  y1 = -(u/b)(t - (1 - e^{-bt})/b)
    t = TIMES
    if b == 0.0:
        v1, y1 = -u * t, -u * t**2 / 2
    else:
        v1 = -(u / b) * -np.expm1(-b * t)
        y1 = -(u / b) * (t + np.expm1(-b * t) / b)
    trace = simulate(u, b)
    np.testing.assert_allclose(trace["v1"][0], v1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(trace["y1"][0], y1, rtol=1e-9, atol=1e-6)


def test_followers_closed_form_under_full_throttle():
    # Full throttle, no brake: y1 = -t^2/2. Car 2 keeps (v = 0) until its gap 10 + t^2/2 hits
    # 15 at s = sqrt(10), then chases: v2 = t - s, y2 = 10 - (t - s)^2 / 2; its gap keeps growing
    # (10 + s (t - s/2)), so it never leaves Chasing. By induction car i starts chasing at
    # (i - 1) s: y_i = 10 (i - 1) - (t - (i - 1) s)^2 / 2.
    s = math.sqrt(10.0)
    trace = simulate(1.0, 0.0)
    for i in range(2, 6):
        start = (i - 1) * s
        lag = np.maximum(TIMES - start, 0.0)
        np.testing.assert_allclose(trace[f"y{i}"][0], 10.0 * (i - 1) - lag**2 / 2, atol=2e-4)
        np.testing.assert_allclose(trace[f"v{i}"][0], lag, atol=1e-2)


def test_mode_kernels_hand_computed():
    # Braking is (almost) never reached from the benchmark's initial state (see the docs), so
    # its dynamics and every guard are checked on the chart kernels directly.
    from mtlfalsify.systems.chasing_cars import (
        BRAKING,
        CHASING,
        KEEPING,
        _advance,
        _transition,
    )

    y, v = _advance(BRAKING, 3.0, 2.0, 0.5)  # v' = -v, y' = -v
    assert v == pytest.approx(2.0 * math.exp(-0.5))
    assert y == pytest.approx(3.0 - 2.0 * (1 - math.exp(-0.5)))
    assert _advance(CHASING, 3.0, 2.0, 0.5) == pytest.approx((3.0 - 1.0 - 0.125, 2.5))
    assert _advance(KEEPING, 3.0, 2.0, 0.5) == pytest.approx((4.0, 2.0))
    assert _transition(KEEPING, 15.0) == (CHASING, 15.0)
    assert _transition(KEEPING, 5.0) == (BRAKING, 5.0)
    assert _transition(KEEPING, 10.0)[0] == KEEPING
    assert _transition(CHASING, 10.0) == (KEEPING, 10.0)
    assert _transition(CHASING, 19.0)[0] == CHASING
    assert _transition(BRAKING, 20.0) == (CHASING, 20.0)
    assert _transition(BRAKING, 6.0)[0] == BRAKING


def test_step_sizes_agree_on_a_hard_stop():
    throttle = np.where(TIMES < 20.0, 1.0, 0.0)
    brake = np.where(TIMES < 20.0, 0.0, 1.0)
    fine = simulate(throttle, brake, ChasingCars(max_step=0.0005))
    coarse = simulate(throttle, brake)
    for i in range(1, 6):
        np.testing.assert_allclose(coarse[f"y{i}"], fine[f"y{i}"], atol=0.05)


def test_halving_the_step_keeps_spec_relevant_outputs():
    rng = np.random.default_rng(0)
    space = ChasingCars().default_search_space()
    x0, inputs = space.decode(rng.random((40, space.dim)))
    a = ChasingCars(max_step=0.005).simulate(x0, inputs, space.times)
    b = ChasingCars(max_step=0.0025).simulate(x0, inputs, space.times)
    diffs = [
        np.abs(a[f"y{i}"] - a[f"y{i - 1}"] - (b[f"y{i}"] - b[f"y{i - 1}"])) for i in range(2, 6)
    ]
    worst = np.max(diffs, axis=(0, 2))  # per sample, over gaps and time
    assert np.median(worst) < 0.01
    assert np.quantile(worst, 0.9) < 0.1


def test_batch_equals_single_runs():
    rng = np.random.default_rng(1)
    space = ChasingCars().default_search_space(instance=1)
    x0, inputs = space.decode(rng.random((3, space.dim)))
    batch = ChasingCars().simulate(x0, inputs, space.times)
    for b in range(3):
        one = ChasingCars().simulate({}, {k: v[b : b + 1] for k, v in inputs.items()}, space.times)
        for name in batch.names:
            np.testing.assert_array_equal(batch[name][b], one[name][0])


def test_trace_signals_and_non_uniform_times():
    times = np.array([0.0, 0.3, 1.0, 2.5])
    trace = simulate(0.5, 0.0, times=times)
    assert set(trace.names) == {
        *(f"y{i}" for i in range(1, 6)),
        *(f"v{i}" for i in range(1, 6)),
        "throttle",
        "brake",
    }
    np.testing.assert_allclose(trace["y1"][0], -0.25 * times**2, atol=1e-12)


def test_bad_inputs():
    cc = ChasingCars()
    with pytest.raises(ConfigError, match="missing"):
        cc.simulate({}, {"throttle": np.zeros((1, 3))}, np.arange(3.0))
    with pytest.raises(ConfigError, match="shape"):
        cc.simulate({}, {"throttle": np.zeros((1, 3)), "brake": np.zeros((2, 3))}, np.arange(3.0))
    with pytest.raises(ConfigError, match="fixed initial"):
        cc.simulate(
            {"y1": np.zeros(1)},
            {"throttle": np.zeros((1, 3)), "brake": np.zeros((1, 3))},
            np.arange(3.0),
        )
    with pytest.raises(ConfigError, match="max_step"):
        simulate(0.0, 0.0, ChasingCars(max_step=0.0))
    with pytest.raises(ConfigError, match="instances"):
        cc.default_search_space(instance=3)


def test_default_spaces():
    space2 = ChasingCars().default_search_space()
    assert space2.horizon == 100.0
    assert list(space2.inputs) == ["throttle", "brake"]
    assert all(s.min_dwell == 5.0 and s.interpolation == "constant" for s in space2.inputs.values())
    space1 = ChasingCars().default_search_space(instance=1)
    assert all(s.interpolation == "pchip" for s in space1.inputs.values())


def test_system_registry():
    assert isinstance(load_system("chasing-cars"), ChasingCars)
    assert isinstance(load_system("mtlfalsify.systems.chasing_cars:ChasingCars"), ChasingCars)
    from mtlfalsify.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="did you mean 'chasing-cars'"):
        load_system("chasingcars")
    with pytest.raises(ConfigError, match="cannot import"):
        load_system("no_such_module_xyz:Thing")
    with pytest.raises(ConfigError, match="no attribute"):
        load_system("mtlfalsify.systems:Nope")


def test_plain_python_kernel_matches_the_compiled_one():
    # Without numba the same kernel runs as plain Python; both must give the same numbers.
    import types

    from mtlfalsify.systems import chasing_cars

    if not hasattr(chasing_cars._integrate, "py_func"):
        pytest.skip("numba is not installed: the kernel already is plain Python")
    namespace = dict(vars(chasing_cars))
    for name, value in vars(chasing_cars).items():  # every kernel function, as plain Python
        if hasattr(value, "py_func"):
            namespace[name] = types.FunctionType(value.py_func.__code__, namespace, name)
    plain = namespace["_integrate"]
    times = np.linspace(0.0, 12.0, 121)
    rng = np.random.default_rng(5)
    throttle, brake = rng.random((2, 2, times.size))
    compiled_out = np.empty((10, 2, times.size))
    plain_out = np.empty_like(compiled_out)
    chasing_cars._integrate(times, throttle, brake, 0.005, compiled_out)
    plain(times, throttle, brake, 0.005, plain_out)
    np.testing.assert_allclose(plain_out, compiled_out, rtol=1e-12, atol=1e-12)
