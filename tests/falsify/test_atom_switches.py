"""Atom truth changes (Spec.atom_switches) and the falsifiers that rank ties by them.

The count is checked against its definition by hand and against the reference engine's
Boolean semantics on random formulas and traces; cross-entropy's use of it (the elite of a flat
round, the fitted face weights) by hand; and end to end on a planted flat needle that the
count leads to and uniform sampling cannot find.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from mtlfalsify import Trace, parse
from mtlfalsify.falsify import falsify
from mtlfalsify.falsify.base import Falsifier
from mtlfalsify.falsify.cross_entropy import CrossEntropy
from mtlfalsify.falsify.portfolio import Portfolio
from mtlfalsify.falsify.space import SearchSpace
from mtlfalsify.semantics import reference
from mtlfalsify.semantics.robustness import compile_formula
from mtlfalsify.syntax import ast
from mtlfalsify.syntax.ast import signals_of
from tests.semantics.strategies import traces_and_formulas


def test_atom_switches_by_hand():
    trace = Trace([0, 1, 2, 3], {"x": [1.0, -1.0, 1.0, 1.0], "y": [0.0, 2.0, 0.0, 0.5]})
    band = "set band = box(lo=[0.4], hi=[3])\n"
    # x > 0: T F T T (2 changes); y < 1: T F T T (2 changes); the constant folds away
    assert parse("G (x > 0 -> F[0, 1] y < 1) & true").atom_switches(trace) == 4
    # an atom and its complement change together: x <= 0, !(x <= 0), x > 0 count once
    assert parse("(x <= 0) | !(x <= 0)").atom_switches(trace) == 2
    assert parse("(x <= 0) | x > 0 | !(x > 0) | x < 5").atom_switches(trace) == 2
    assert parse(band + "spec s = y in band | y not in band").atom_switches(trace) == 3
    # a predicate holding exactly at 0 (x >= 1 at x = 1): truth, not the sign of robustness
    assert parse("x >= 1").atom_switches(trace) == 2
    assert parse(band + "spec s = y in band").atom_switches(trace) == 3  # F T F T
    assert parse("1 < 2").atom_switches(trace) == 0
    assert parse("x > 0").atom_switches(Trace([0], {"x": [1.0]})) == 0


def test_atom_switches_of_a_batch_are_those_of_its_traces():
    spec = parse("G (x > 0 -> F[0, 1] y < 1)")
    x = np.array([[1.0, -1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0], [-1.0, 1.0, -1.0, 1.0]])
    y = np.zeros_like(x)
    batch = spec.atom_switches(Trace([0, 1, 2, 3], {"x": x, "y": y}))
    assert batch.dtype == np.int64
    np.testing.assert_array_equal(batch, [2, 0, 3])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=traces_and_formulas())
def test_atom_switches_equal_the_reference_truth_changes_of_every_distinct_atom(case):
    trace, formula = case
    monitor = compile_formula(formula)
    expected = 0
    for atom in _distinct_atoms(formula):
        holds = np.asarray(reference.satisfaction_signal(atom, trace))
        expected = expected + np.count_nonzero(holds[..., 1:] != holds[..., :-1], axis=-1)
    np.testing.assert_array_equal(monitor.atom_switches(trace), expected)


def _distinct_atoms(formula):
    """The formula's atoms that read a signal, an atom and its complement taken once."""
    flip = {"<": ">=", "<=": ">"}
    found = {}
    stack = [formula]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Predicate):
            if signals_of(node):
                key = ast.Predicate(flip.get(node.op, node.op), node.left, node.right)
                found.setdefault(key, node)
        elif isinstance(node, ast.InSet):
            if signals_of(node):
                found.setdefault(dataclasses.replace(node, negated=False), node)
        else:
            stack.extend(child for child in ast.children(node) if isinstance(child, ast.Formula))
    return list(found.values())


def test_missing_signal_is_located():
    from mtlfalsify.errors import TraceError

    with pytest.raises(TraceError, match="y"):
        parse("y > 0").atom_switches(Trace([0, 1], {"x": [1.0, 2.0]}))


# ---------------------------------------------------------------- cross-entropy


def test_a_flat_round_ranks_by_more_switches_then_by_arrival():
    opt = CrossEntropy(samples=8, elite_fraction=0.25, patience=0, seed=0)
    opt.reset(dim=2)
    points = opt.ask(8)
    switches = np.array([0, 5, 1, 5, 2, 0, 9, 0], dtype=float)
    opt.tell_with_switches(points, np.full(8, 0.5), switches)
    np.testing.assert_array_equal(opt._elite, points[[6, 1]])  # 9, then the first 5
    # robustness ranks first: a lower one beats any switch count
    points = opt.ask(8)
    rho = np.full(8, 0.5)
    rho[7] = 0.1
    opt.tell_with_switches(points, rho, np.arange(8.0))
    np.testing.assert_array_equal(opt._elite[0], points[7])


def test_face_weights_are_fitted_to_the_elites_share_on_the_bounds():
    opt = CrossEntropy(samples=4, elite_fraction=0.5, smoothing=0.3, patience=0, seed=0)
    opt.reset(dim=3)
    np.testing.assert_array_equal(opt.face_weights, 0.5)
    points = np.array([[0.0, 0.2, 1.0], [1.0, 0.3, 0.4], [0.5, 0.5, 0.5], [0.7, 0.1, 0.9]])
    opt.ask(4)
    opt.tell_with_switches(points, np.ones(4), np.array([3.0, 2.0, 1.0, 0.0]))
    # the elite is points 0 and 1: coordinate 0 on a bound in both, 1 in neither, 2 in one
    np.testing.assert_allclose(opt.face_weights, 0.3 * 0.5 + 0.7 * np.array([1.0, 0.0, 0.5]))


def test_after_a_ranked_flat_round_the_fit_is_sampled_with_its_face_weights():
    opt = CrossEntropy(family="gaussian", samples=4000, min_std=0.01, patience=0, seed=1)
    opt.reset(dim=2)
    points = opt.ask(4000)
    switches = -np.abs(points - 0.3).sum(axis=1)  # more switches nearer (0.3, 0.3)
    opt.tell_with_switches(points, np.ones(4000), switches)
    opt.face_weights = np.array([0.0, 0.8])
    after = opt.ask(4000)
    # coordinate 0: the fit (mean pulled toward 0.3), never moved to a face
    assert np.isin(after[:, 0], [0.0, 1.0]).mean() < 0.05  # only the clipped Gaussian
    assert abs(after[:, 0].mean() - 0.3) < abs(after[:, 0].mean() - 0.5)
    # coordinate 1: at a bound with probability 0.8 (+ the clipped Gaussian's own share)
    assert 0.77 < np.isin(after[:, 1], [0.0, 1.0]).mean() < 0.83
    # tied switch counts (or none): the uniform-or-bounds draw that ignores the fit
    tied = CrossEntropy(family="gaussian", samples=4000, patience=0, seed=1)
    tied.reset(dim=2)
    pts = tied.ask(4000)
    tied.tell_with_switches(pts, np.ones(4000), np.full(4000, 3.0))
    again = tied.ask(4000)
    assert abs(np.isin(again, [0.0, 1.0]).mean() - 0.5) < 0.03
    assert abs(again[~np.isin(again, [0.0, 1.0])].mean() - 0.5) < 0.02


def test_switch_counts_are_validated():
    from mtlfalsify.errors import ConfigError

    opt = CrossEntropy(samples=4, seed=0)
    opt.reset(dim=2)
    points = opt.ask(4)
    with pytest.raises(ConfigError, match="one switch count per point"):
        opt.tell_with_switches(points, np.ones(4), np.ones(3))
    with pytest.raises(ConfigError, match="one switch count per point"):
        opt.tell_with_switches(points, np.ones(4), np.array([1.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ConfigError, match="one switch count per point"):
        opt.tell_with_switches(points, np.ones(4), np.array([1.0, np.inf, 0.0, 0.0]))


# ---------------------------------------------------------------- through falsify


class Needle:
    """A flat spec's counterexample at a needle, its atom's switch count rising toward it.

    ``z(t)`` is a square wave with ``round(20 (1 - |x - c| / sqrt(d)))`` level changes and
    ``y = 3`` at the last sample when ``|x - c| < 0.06``, else 1: ``G (z < 0.5 -> y < 2)``
    has robustness 1 on every input but the needle's, where it is -0.5 when z is low there.
    """

    centre = np.array([0.37, 0.61, 0.52])

    def simulate(self, x0, inputs, times):
        x = np.stack([x0[f"x{j}"] for j in range(3)], axis=1)
        distance = np.linalg.norm(x - self.centre, axis=1)
        changes = np.rint(20 * (1 - distance / math.sqrt(3))).astype(int)
        index = np.arange(len(times))
        z = (np.minimum(index[None, :], changes[:, None]) % 2).astype(float)
        z[:, -1] = 0.0
        y = np.ones((len(x), len(times)))
        y[distance < 0.06, -1] = 3.0
        return Trace(times, {"z": z, "y": y})


NEEDLE_SPACE = SearchSpace({f"x{j}": (0.0, 1.0) for j in range(3)}, {}, horizon=29.0, dt=1.0)


class RobustnessOnly:
    """The same spec without ``atom_switches``: a stand-in that gives robustness only."""

    def __init__(self, spec):
        self.spec = spec

    def robustness(self, trace):
        return self.spec.robustness(trace)


def test_the_switch_count_leads_cross_entropy_to_a_flat_needle():
    spec = parse("G (z < 0.5 -> y < 2)")
    # uniform's chance per sample is the ball's volume, 4/3 pi 0.06^3 = 0.09 %: about 1 in 3
    # runs of 400; the switch counts lead every run to it
    for seed in range(3):
        guided = falsify(Needle(), spec, NEEDLE_SPACE, budget=400, seed=seed)
        assert guided.falsified, seed
    blind = [
        falsify(Needle(), RobustnessOnly(spec), NEEDLE_SPACE, budget=400, seed=seed).falsified
        for seed in range(3)
    ]
    assert sum(blind) <= 1


class Recorder(Falsifier):
    """Uniform proposals; records what ``falsify`` tells it."""

    name = "recorder"

    def __init__(self, *, uses=True, seed=0):
        super().__init__(seed=seed)
        self.uses = uses

    @property
    def batch_size(self):
        return 5

    def _start(self):
        self.uses_atom_switches = self.uses
        self.told = []

    def ask(self, n):
        return self.rng.random((n, self.dim))

    def tell(self, points, robustness):
        self.told.append(None)

    def tell_with_switches(self, points, robustness, switches):
        self.told.append(np.asarray(switches))


def test_falsify_computes_switches_only_for_a_falsifier_that_uses_them_and_a_real_spec():
    spec = parse("G (z < 0.5 -> y < 2)")
    rec = Recorder()
    falsify(Needle(), spec, NEEDLE_SPACE, method=rec, budget=20, corners=0)
    assert len(rec.told) == 4
    assert all(t is not None and t.shape == (5,) for t in rec.told)
    assert (np.concatenate(rec.told) > 0).all()  # z always changes level at least once here
    off = Recorder(uses=False)
    falsify(Needle(), spec, NEEDLE_SPACE, method=off, budget=20, corners=0)
    assert off.told == [None] * 4
    stand_in = Recorder()
    falsify(Needle(), RobustnessOnly(spec), NEEDLE_SPACE, method=stand_in, budget=20, corners=0)
    assert stand_in.told == [None] * 4


def test_the_portfolio_passes_switch_counts_to_the_members_that_use_them():
    portfolio = Portfolio(members=["uniform", "cross-entropy:samples=10"], warmup=10, seed=0)
    portfolio.reset(dim=2)
    assert portfolio.uses_atom_switches
    told = []
    member = portfolio._falsifiers[1]
    original = member.tell_with_switches
    member.tell_with_switches = lambda p, r, s: (told.append(s), original(p, r, s))
    for _ in range(4):
        points = portfolio.ask(portfolio.batch_size)
        portfolio.tell_with_switches(points, np.ones(len(points)), np.arange(len(points)) * 1.0)
    assert len(told) == portfolio.choices.count(1) >= 1
    only_uniform = Portfolio(members=["uniform"], seed=0)
    only_uniform.reset(dim=2)
    assert not only_uniform.uses_atom_switches
