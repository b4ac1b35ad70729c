"""Cheap analytic systems and specs with planted violation regions."""

import numpy as np
import pytest

from mtlfalsify.falsify.space import InputSignal, SearchSpace
from mtlfalsify.trace import Trace


class Bowl:
    """y(t) = |x0 - c|^2 + t * (u(t) - 0.5)^2: a batched numpy System.

    With the spec G (y >= r^2) the violation region is the ball of radius r around c (in the
    initial states) with u near 0.5 at the start: tiny for uniform sampling, easy to descend.
    """

    def __init__(self, centre):
        self.centre = np.asarray(centre, dtype=float)
        self.calls = 0

    def simulate(self, x0, inputs, times):
        self.calls += 1
        x = np.stack([x0[f"x{j}"] for j in range(len(self.centre))], axis=1)
        dist2 = ((x - self.centre) ** 2).sum(axis=1)
        y = dist2[:, None] + times[None, :] * (inputs["u"] - 0.5) ** 2
        return Trace(times, {"y": y})


class AlwaysAbove:
    """Robustness min_t (y - level): a stand-in for mtlfalsify.parse('G (y >= level)')."""

    name = "above"
    text = "G (y >= level)"
    signals = frozenset({"y"})

    def __init__(self, level):
        self.level = level

    def robustness(self, trace):
        return (trace["y"] - self.level).min(axis=-1)


@pytest.fixture
def bowl_problem():
    centre = [0.8, 0.3, 0.6, 0.2]
    space = SearchSpace(
        {f"x{j}": (0.0, 1.0) for j in range(4)},
        {"u": InputSignal((0.0, 1.0), 2, "linear")},
        horizon=1.0,
        dt=0.25,
    )
    return Bowl(centre), AlwaysAbove(0.1**2), space
