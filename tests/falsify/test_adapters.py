import numpy as np
import pytest

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import CallableSystem, falsify
from mtlfalsify.falsify.space import InputSignal, SearchSpace
from mtlfalsify.trace import Trace

from .conftest import AlwaysAbove


def one_run(x0, inputs, times):
    """A per-sample simulator: y(t) = a + cumulative sum of u (picklable: module level)."""
    return {"y": x0["a"] + np.cumsum(inputs["u"])}


def one_trace(x0, inputs, times):
    return Trace(times, {"y": x0["a"] * np.ones_like(times)})


X0 = {"a": np.array([0.0, 1.0, 2.0])}
INPUTS = {"u": np.arange(12.0).reshape(3, 4)}
TIMES = np.arange(4.0)


def test_looped_matches_hand_computed():
    trace = CallableSystem(one_run).simulate(X0, INPUTS, TIMES)
    assert trace.batch_size == 3
    np.testing.assert_array_equal(trace["y"][1], 1.0 + np.cumsum([4.0, 5.0, 6.0, 7.0]))
    assert CallableSystem(one_trace).simulate(X0, INPUTS, TIMES)["y"][2].tolist() == [2.0] * 4


def test_process_pool_gives_the_same_trace():
    looped = CallableSystem(one_run).simulate(X0, INPUTS, TIMES)
    with CallableSystem(one_run, workers=2) as pooled:
        trace = pooled.simulate(X0, INPUTS, TIMES)
        again = pooled.simulate(X0, INPUTS, TIMES)  # the pool is reused
    np.testing.assert_array_equal(trace["y"], looped["y"])
    np.testing.assert_array_equal(again["y"], looped["y"])
    assert pooled._pool is None  # closed on exit


def test_adapter_drives_falsify():
    space = SearchSpace({"a": (0.0, 1.0)}, {"u": InputSignal((0, 1), 2, "linear")}, horizon=3, dt=1)
    result = falsify(CallableSystem(one_run), AlwaysAbove(0.3), space, method="uniform", budget=200)
    assert result.falsified
    assert result.trace["u"].shape == (4,)  # the inputs are added to the saved trace


def test_bad_callables_and_results():
    with pytest.raises(ConfigError, match="callable"):
        CallableSystem(3)
    with pytest.raises(ConfigError, match="workers"):
        CallableSystem(one_run, workers=-1)
    with pytest.raises(ConfigError, match="mapping"):
        CallableSystem(lambda *a: 3.0).simulate(X0, INPUTS, TIMES)
    flaky = iter([{"y": np.zeros(4)}, {"z": np.zeros(4)}, {"y": np.zeros(4)}])
    with pytest.raises(ConfigError, match="sample 1"):
        CallableSystem(lambda *a: next(flaky)).simulate(X0, INPUTS, TIMES)
    with pytest.raises(ConfigError, match="batch size"):
        CallableSystem(one_run).simulate({"a": np.zeros(2)}, INPUTS, TIMES)
