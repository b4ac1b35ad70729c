"""The corner phase (mtlfalsify.falsify.corners) and its place in falsify's loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import FalsificationResult, falsify
from mtlfalsify.falsify.corners import (
    MAX_FACES,
    MAX_SIGNAL_CORNERS,
    corner_points,
    default_corner_count,
)
from mtlfalsify.falsify.space import InputSignal, SearchSpace
from mtlfalsify.falsify.uniform import UniformRandom
from mtlfalsify.trace import Trace


def small_space():
    """x in [0, 2]; u piecewise constant, 2 segments, free switch time (coordinate 3)."""
    return SearchSpace(
        {"x": (0.0, 2.0)},
        {"u": InputSignal((0.0, 1.0), 2, "constant", min_dwell=0.5)},
        horizon=2.0,
        dt=0.5,
    )


def test_corners_then_faces_exactly_on_a_small_space():
    points = corner_points(small_space(), 12, seed=0)
    # columns: x, u[0], u[1], u.switch[0]; u held at a bound means both its values equal
    assert points[:8].tolist() == [
        [0.0, 0.0, 0.0, 0.5],  # x lo, u lo
        [0.0, 1.0, 1.0, 0.5],  # x lo, u hi
        [1.0, 0.0, 0.0, 0.5],
        [1.0, 1.0, 1.0, 0.5],
        [0.0, 0.5, 0.5, 0.5],  # faces: one group at a bound, the other at mid
        [1.0, 0.5, 0.5, 0.5],
        [0.5, 0.0, 0.0, 0.5],
        [0.5, 1.0, 1.0, 0.5],
    ]
    assert np.isin(points[8:], [0.0, 1.0]).all()  # random vertices of the parameter box
    assert default_corner_count(small_space()) == 4 + 4 + 4
    x0, inputs = small_space().decode(points[1])
    assert x0["x"].tolist() == [0.0]
    assert inputs["u"].tolist() == [[1.0] * 5]


def test_degenerate_bounds_are_not_a_group():
    space = SearchSpace(
        {"fixed": (3.0, 3.0)},
        {"u": InputSignal((0.0, 1.0), 3, "pchip"), "v": InputSignal((2.0, 2.0), 2, "linear")},
        horizon=1.0,
        dt=0.5,
    )
    assert default_corner_count(space) == 2 + 2  # m = 1: two corners, no faces, two vertices
    points = corner_points(space, 2, seed=0)
    assert points.tolist() == [[0.5, 0.0, 0.0, 0.0, 0.5, 0.5], [0.5, 1.0, 1.0, 1.0, 0.5, 0.5]]


def test_no_active_group_means_no_phase():
    space = SearchSpace({"x": (1.0, 1.0)}, horizon=1.0, dt=1.0)
    assert default_corner_count(space) == 0
    assert corner_points(space, 3, seed=0).tolist() == [[0.5]] * 3


def test_many_groups_are_capped_and_ordered():
    m = 40
    space = SearchSpace({f"x{i}": (0.0, 1.0) for i in range(m)}, horizon=1.0, dt=1.0)
    assert default_corner_count(space) == 2 * MAX_SIGNAL_CORNERS + MAX_FACES
    points = corner_points(space, MAX_SIGNAL_CORNERS + MAX_FACES, seed=5)
    corners, faces = points[:MAX_SIGNAL_CORNERS], points[MAX_SIGNAL_CORNERS:]
    assert (corners[0] == 0).all()
    assert (corners[1] == 1).all()
    assert (corners[2:42] == np.eye(m)).all()
    assert (corners[42:] == (1 - np.eye(m))[:22]).all()
    assert len({row.tobytes() for row in corners}) == MAX_SIGNAL_CORNERS
    assert ((faces == 0.5).sum(axis=1) == m - 1).all()  # one group off the middle
    assert faces[0, 0] == 0.0
    assert faces[1, 0] == 1.0
    assert faces[2, 1] == 0.0


def test_random_corners_beyond_the_listed_ones_are_distinct_and_seeded():
    m = 8  # 2^8 > 64: all-low, all-high, 16 one-off corners, then 46 drawn
    space = SearchSpace({f"x{i}": (0.0, 1.0) for i in range(m)}, horizon=1.0, dt=1.0)
    a, b = corner_points(space, 64, seed=1), corner_points(space, 64, seed=2)
    assert len({row.tobytes() for row in a}) == 64
    assert (a[:18] == b[:18]).all()
    assert not (a[18:] == b[18:]).all()
    assert (corner_points(space, 64, seed=1) == a).all()


@st.composite
def spaces(draw):
    initial = {
        f"x{i}": tuple(sorted(draw(st.lists(st.floats(-5, 5), min_size=2, max_size=2))))
        for i in range(draw(st.integers(0, 3)))
    }
    inputs = {}
    for i in range(draw(st.integers(0 if initial else 1, 3))):
        lo, hi = sorted(draw(st.lists(st.floats(-5, 5), min_size=2, max_size=2)))
        kind = draw(st.sampled_from(["constant", "dwell", "linear", "pchip"]))
        k = draw(st.integers(1 if kind in ("constant", "dwell") else 2, 4))
        dwell = draw(st.floats(0.0, 4.0 / k)) if kind == "dwell" else None
        interpolation = "constant" if kind == "dwell" else kind
        inputs[f"u{i}"] = InputSignal((lo, hi), k, interpolation, min_dwell=dwell)
    return SearchSpace(initial, inputs, horizon=4.0, dt=0.5)


@settings(max_examples=60, deadline=None)
@given(spaces(), st.integers(1, 200), st.integers(0, 2**32))
def test_the_phase_stays_in_bounds_and_holds_signals_at_their_bounds(space, count, seed):
    points = corner_points(space, count, seed)
    assert points.shape == (count, space.dim)
    assert ((points >= 0) & (points <= 1)).all()
    x0, inputs = space.decode(points)  # decode checks the box; the dwell holds by construction
    for name, (lo, hi) in space.initial.items():
        assert ((x0[name] >= lo) & (x0[name] <= hi)).all()
    m = sum(lo < hi for lo, hi in space.initial.values())
    m += sum(sig.bounds[0] < sig.bounds[1] for sig in space.inputs.values())
    corners = min(count, 2**m, MAX_SIGNAL_CORNERS) if m else 0
    for name, sig in space.inputs.items():
        lo, hi = sig.bounds
        assert ((inputs[name] >= lo) & (inputs[name] <= hi)).all()
        if lo < hi:  # in a signal corner every input is constant at a bound
            held = inputs[name][:corners]  # (pchip through equal knots: up to rounding)
            tol = 1e-12 * max(1.0, abs(lo), abs(hi))
            at_bound = (np.abs(held - lo) <= tol) | (np.abs(held - hi) <= tol)
            assert at_bound.all()
            assert (np.abs(held - held[:, :1]) <= tol).all()


class Corner:
    """y(t) = distance of (x, u(t), w(t)) from the corner (x lo, u hi, w lo): zero only there."""

    def simulate(self, x0, inputs, times):
        x = np.abs(x0["x"])[:, None]
        dist = np.maximum(np.maximum(x, np.abs(inputs["u"] - 1.0)), np.abs(inputs["w"]))
        return Trace(times, {"y": dist})


class FarFromCorner:
    """G (y >= 0.01): violated only within 0.01 of the corner in every coordinate."""

    name = "corner"
    text = "G (y >= 0.01)"

    def robustness(self, trace):
        return (trace["y"] - 0.01).min(axis=-1)


def corner_space():
    signal = InputSignal((0.0, 1.0), 4, "constant", min_dwell=0.5)
    return SearchSpace({"x": (0.0, 1.0)}, {"u": signal, "w": signal}, horizon=4.0, dt=0.5)


@pytest.mark.parametrize("method", ["uniform", "montecarlo", "cross-entropy", "cma"])
def test_a_vertex_only_counterexample_is_found_in_the_phase(method):
    result = falsify(Corner(), FarFromCorner(), corner_space(), method=method, budget=500)
    assert result.falsified
    assert result.corners == 2**3 + 2 * 3 + 2**3
    # bits (x, u, w) = (0, 1, 0): the third signal corner, within 2^m + 1 simulations
    assert result.simulations_to_falsification == 3 <= 2**3 + 1


def test_without_the_phase_the_vertex_is_not_found():
    result = falsify(
        Corner(), FarFromCorner(), corner_space(), method="uniform", budget=500, corners=0
    )
    assert not result.falsified
    assert result.corners == 0
    assert [r.simulations for r in result.history] == list(range(50, 501, 50))


class Never:
    """Robustness 1 for every trace: nothing falsifies, every run spends its budget."""

    def robustness(self, trace):
        return np.ones(trace.batch_size)


class Recording(UniformRandom):
    """Uniform sampling that records every tell."""

    def _start(self):
        super()._start()
        self.told = []

    def tell(self, points, robustness):
        self.told.append(points.copy())


def test_budget_accounting_and_the_falsifier_is_not_told_the_phase():
    space = corner_space()
    opt = Recording(seed=3)
    result = falsify(Corner(), Never(), space, method=opt, budget=130, seed=3, corners=40)
    assert result.simulations == 130
    assert result.corners == 40
    assert [r.simulations for r in result.history] == [40, 90, 130]
    assert [len(p) for p in opt.told] == [50, 40]  # never the corner round
    fresh = Recording(seed=3)
    fresh.reset(space.dim)
    assert (np.concatenate(opt.told) == fresh.ask(90)[:90]).all()  # own stream untouched
    short = falsify(Corner(), Never(), space, method="uniform", budget=5, seed=0, corners=9)
    assert short.simulations == 5
    assert short.corners == 5  # the phase is cut to the budget
    default = falsify(Corner(), Never(), space, method="uniform", budget=31, seed=0)
    assert default.corners == 15  # the default phase (22) leaves the falsifier half the budget
    assert [r.simulations for r in default.history] == [15, 31]


def test_same_seed_same_run_and_the_count_is_saved(tmp_path):
    space = corner_space()
    far = FarFromCorner()
    far.robustness = lambda trace: trace["y"].max(axis=-1)  # varies, never negative
    runs = [
        falsify(Corner(), far, space, method="cross-entropy", budget=200, seed=s) for s in (4, 4, 5)
    ]
    assert [r.robustness for r in runs[:2]] == [runs[0].robustness] * 2
    assert (runs[0].point == runs[1].point).all()
    assert runs[0].history[1:] != ()
    assert [r.round_min for r in runs[0].history] == [r.round_min for r in runs[1].history]
    assert [r.round_min for r in runs[0].history] != [r.round_min for r in runs[2].history]
    folder = runs[0].save(tmp_path / "run")
    assert FalsificationResult.load(folder).corners == runs[0].corners == 22
    data = (folder / "result.json").read_text().replace('"corners": 22,', "")
    (folder / "result.json").write_text(data)
    assert FalsificationResult.load(folder).corners == 0  # written before the phase existed


@pytest.mark.parametrize("bad", [-1, 100_001, 2.5, True, "4"])
def test_bad_corner_counts_are_config_errors(bad):
    with pytest.raises(ConfigError, match=r"corners must be an integer in \[0, 100,000\]"):
        falsify(Corner(), FarFromCorner(), corner_space(), budget=10, corners=bad)


def test_a_falsifier_can_opt_out_of_the_default_phase():
    class NoCorners(UniformRandom):
        corners_by_default = False

    space = corner_space()
    assert falsify(Corner(), Never(), space, method=NoCorners(), budget=60).corners == 0
    asked = falsify(Corner(), Never(), space, method=NoCorners(), budget=60, corners=5)
    assert asked.corners == 5
    assert [r.simulations for r in asked.history] == [5, 55, 60]


def test_twenty_thousand_groups_stay_within_the_caps():
    m = 20_000  # an m x m table of patterns would be 3.2 GB
    space = SearchSpace({f"x{i}": (0.0, 1.0) for i in range(m)}, horizon=1.0, dt=1.0)
    assert default_corner_count(space) == 2 * MAX_SIGNAL_CORNERS + MAX_FACES
    points = corner_points(space, MAX_SIGNAL_CORNERS + MAX_FACES + 1, seed=0)
    assert points.shape == (MAX_SIGNAL_CORNERS + MAX_FACES + 1, m)
    assert (points[2:64] == np.eye(62, m)).all()  # the one-off corners of all-low, in order
    assert points[64, 0] == 0.0
    assert points[65, 0] == 1.0
    assert (points[64:128, 32:] == 0.5).all()  # 64 faces: groups 0..31 only
