"""The machine's decisions (mtlfalsify.machine): each side forced, each side right."""

import json
import os
import subprocess
import sys

import pytest

from mtlfalsify import machine
from mtlfalsify.errors import ConfigError

# Each built-in system's outputs on a few random inputs over a short horizon, as JSON.
_SIMULATE = """
import json, sys
import numpy as np
from mtlfalsify import machine
from mtlfalsify.systems.afc import AbstractFuelControl
from mtlfalsify.systems.automatic_transmission import AutomaticTransmission
from mtlfalsify.systems.chasing_cars import ChasingCars
from mtlfalsify.systems.f16 import F16

out = {"numba": machine.numba_enabled()}
systems = (("cc", ChasingCars()), ("at", AutomaticTransmission()), ("afc", AbstractFuelControl()),
           ("f16", F16()))
for name, system in systems:
    space = system.default_search_space()
    x0, inputs = space.decode(np.random.default_rng(3).random((2, space.dim)))
    times = space.times[: 1 + len(space.times) // 20]  # a short horizon: plain Python is slow
    if name == "f16":  # 10 s: through the GCAS's roll, pull and level modes
        times = space.times[:1001]
    inputs = {k: v[:, : times.size] for k, v in inputs.items()}
    trace = system.simulate(x0, inputs, times)
    out[name] = {k: trace[k].tolist() for k in trace.names}
json.dump(out, sys.stdout)
"""


def _simulate(numba: str) -> dict:
    env = {**os.environ, machine.NUMBA_VARIABLE: numba}
    done = subprocess.run(
        [sys.executable, "-c", _SIMULATE], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_systems_give_the_same_outputs_with_numba_and_as_plain_python():
    compiled, plain = _simulate("auto"), _simulate("off")
    assert compiled.pop("numba") is True
    assert plain.pop("numba") is False
    assert compiled.keys() == plain.keys() == {"cc", "at", "afc", "f16"}
    for name in compiled:
        assert compiled[name].keys() == plain[name].keys()
        for signal, values in compiled[name].items():
            # the same IEEE operations in the same order (no fastmath): bit for bit
            assert plain[name][signal] == values, (name, signal)


def test_numba_off_uses_the_stand_in(monkeypatch):
    monkeypatch.setenv(machine.NUMBA_VARIABLE, "off")
    assert machine.numba_enabled() is False
    monkeypatch.setenv(machine.NUMBA_VARIABLE, "auto")
    assert machine.numba_enabled() is True


def test_numba_missing_is_the_plain_python_side(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    assert machine.numba_enabled() is False


def test_stand_in_njit_returns_the_function_with_or_without_options():
    def f(x):
        return x + 1

    assert machine._stand_in_njit(f) is f
    assert machine._stand_in_njit(cache=True)(f) is f
    assert machine._stand_in_njit("float64(float64)", cache=True)(f) is f


@pytest.mark.parametrize("value", ["", "auto", "AUTO", " auto "])
def test_auto_forces_nothing(monkeypatch, value):
    monkeypatch.setenv(machine.LIBM_VARIABLE, value)
    assert machine.forced(machine.LIBM_VARIABLE, ("libm", "numpy")) is None


def test_a_forced_side_is_read_and_a_bad_one_is_named(monkeypatch):
    monkeypatch.setenv(machine.LIBM_VARIABLE, "NumPy")
    assert machine.forced(machine.LIBM_VARIABLE, ("libm", "numpy")) == "numpy"
    monkeypatch.setenv(machine.LIBM_VARIABLE, "glibc")
    with pytest.raises(ConfigError, match=r"MTLFALSIFY_LIBM='glibc': expected one of auto, libm"):
        machine.forced(machine.LIBM_VARIABLE, ("libm", "numpy"))
