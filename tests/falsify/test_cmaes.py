"""The cma adapter's box handling (projection or cma's transform) and its stall restarts."""

import numpy as np
import pytest

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import make_falsifier

cma = pytest.importorskip("cma")

from mtlfalsify.falsify.cmaes import clip_penalty  # noqa: E402


def test_clip_penalty_by_hand():
    raw = np.array([[1.5, 0.5], [0.2, -0.1], [0.3, 0.4]])
    rho = np.array([1.0, 3.0, np.inf])  # range over the finite values only: 2
    np.testing.assert_allclose(clip_penalty(raw, rho), [0.1 * 2 * 0.25, 0.1 * 2 * 0.01, 0.0])
    assert clip_penalty(raw, np.full(3, 7.0)).tolist() == [0.0, 0.0, 0.0]  # a flat generation
    assert clip_penalty(raw, np.full(3, np.inf)).tolist() == [0.0, 0.0, 0.0]


def _asked(boundary, generations=5, seed=0):
    opt = make_falsifier("cma", {"boundary": boundary, "sigma0": 1.0}, seed=seed)
    opt.reset(dim=3)
    points = []
    for _ in range(generations):
        p = opt.ask(opt.batch_size)
        points.append(p)
        opt.tell(p, p.sum(axis=1))  # least at the corner 0: the mean walks onto it
    return np.concatenate(points)


def test_projection_puts_samples_on_the_faces_and_the_transform_does_not():
    clipped = _asked("clip")
    on_face = (clipped == 0.0) | (clipped == 1.0)
    assert on_face.mean() > 0.2
    assert (clipped == 0.0).all(axis=1).any()  # the corner itself
    transformed = _asked("transform")
    assert not ((transformed == 0.0) | (transformed == 1.0)).any()
    for points in (clipped, transformed):
        assert points.min() >= 0.0
        assert points.max() <= 1.0


def test_a_counterexample_on_a_corner_of_a_face_is_found_only_by_projection():
    # rho = x0 + x1 - 1e-9 on [0, 1]^4: violated only within 1e-9 of the edge x0 = x1 = 0
    def run(boundary, seed):
        opt = make_falsifier("cma", {"boundary": boundary}, seed=seed)
        opt.reset(dim=4)
        for _ in range(40):
            p = opt.ask(opt.batch_size)
            rho = p[:, 0] + p[:, 1] - 1e-9
            if (rho < 0).any():
                return True
            opt.tell(p, rho)
        return False

    assert all(run("clip", seed) for seed in range(3))
    assert not any(run("transform", seed) for seed in range(3))


def _popsizes(patience, generations=12):
    opt = make_falsifier("cma", {"patience": patience}, seed=1)
    opt.reset(dim=2)
    sizes, level = [], 0.0
    for _ in range(generations):
        p = opt.ask(opt.batch_size)
        sizes.append(len(p))
        level += 1.0  # every generation worse than all before: no new least after the first
        opt.tell(p, level + p.sum(axis=1) * 1e-3)
    return sizes


def test_a_stalled_run_restarts_with_a_doubled_population_after_patience_generations():
    # generation 1 sets the run's least; 2..4 do not lower it; the 5th starts a new run
    assert _popsizes(3)[:8] == [10] * 4 + [20] * 4
    assert _popsizes(0) == [10] * 12


def test_restarts_false_never_restarts():
    opt = make_falsifier("cma", {"patience": 1, "restarts": False}, seed=1)
    opt.reset(dim=2)
    for k in range(6):
        p = opt.ask(opt.batch_size)
        assert len(p) == 10
        opt.tell(p, np.full(len(p), float(k)))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"boundary": "box"}, r"boundary must be one of clip, transform, got 'box'"),
        ({"patience": -1}, r"patience must be an integer in \[0, "),
        ({"patience": True}, r"patience'? must be an integer"),
        ({"patience": 2.5}, r"patience'? must be an integer"),
    ],
)
def test_bad_options_are_refused_when_the_run_starts(options, message):
    with pytest.raises(ConfigError, match=message):
        make_falsifier("cma", options).reset(dim=2)


@pytest.mark.parametrize("boundary", ["clip", "transform"])
def test_same_seed_same_proposals(boundary):
    a, b, c = (_asked(boundary, 4, seed) for seed in (3, 3, 4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_break_ties_orders_equal_values_by_switches_and_keeps_every_other_order():
    from mtlfalsify.falsify.cmaes import break_ties

    values = np.array([0.5, 0.5, 0.5, 0.2, 0.2, 0.5 + 1e-12])
    switches = np.array([1.0, 7.0, 3.0, 0.0, 9.0, 100.0])
    broken = break_ties(values, switches)
    # distinct values keep their order; equal ones go by more switches first
    assert list(np.argsort(broken, kind="stable")) == [4, 3, 1, 2, 0, 5]
    assert np.abs(broken - values).max() <= 0.5e-12 + 1e-18
    assert broken[5] == values[5]  # a value no other equals is kept exactly
    np.testing.assert_array_equal(break_ties(values, np.full(6, 4.0)), values)  # no spread
    distinct = np.array([3.0, 1.0, 2.0])
    np.testing.assert_array_equal(break_ties(distinct, np.array([0.0, 5.0, 9.0])), distinct)
    flat = break_ties(np.full(3, 0.5), np.array([0.0, 2.0, 1.0]))
    assert list(np.argsort(flat)) == [1, 2, 0]
    assert np.abs(flat - 0.5).max() <= 1e-9


def test_a_flat_generation_reaches_cma_ranked_by_switches(monkeypatch):
    opt = make_falsifier("cma", {"population": 4}, seed=0)
    opt.reset(dim=2)
    told = {}
    monkeypatch.setattr(opt._es, "tell", lambda xs, fs: told.update(fs=fs))
    points = opt.ask(4)
    opt.tell_with_switches(points, np.full(4, 0.5), np.array([0.0, 5.0, 2.0, 5.0]))
    assert list(np.argsort(told["fs"], kind="stable")) == [1, 3, 2, 0]
    with pytest.raises(ConfigError, match="one switch count per point"):
        opt.tell_with_switches(opt.ask(4), np.ones(4), np.ones(2))


def test_the_switch_count_leads_cma_to_a_flat_needle():
    from mtlfalsify import parse
    from mtlfalsify.falsify import falsify
    from tests.falsify.test_atom_switches import NEEDLE_SPACE, Needle, RobustnessOnly

    spec = parse("G (z < 0.5 -> y < 2)")  # robustness 1 everywhere but at the needle
    for seed in range(3):
        assert falsify(Needle(), spec, NEEDLE_SPACE, method="cma", budget=400, seed=seed).falsified
    blind = [
        falsify(Needle(), RobustnessOnly(spec), NEEDLE_SPACE, method="cma", budget=400, seed=s)
        for s in range(3)
    ]
    assert sum(r.falsified for r in blind) <= 1
