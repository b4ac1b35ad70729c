import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.errors import ConfigError, UnknownNameError
from mtlfalsify.falsify import (
    CrossEntropy,
    SimulatedAnnealing,
    UniformRandom,
    falsify,
    make_falsifier,
    registry,
)
from mtlfalsify.falsify.base import Falsifier

from .conftest import AlwaysAbove, Bowl

METHODS = ["uniform", "montecarlo", "cross-entropy"]
BUDGET = 2000


def sims_needed(problem, method, seed, options=None):
    system, spec, space = problem
    result = falsify(system, spec, space, method=method, budget=BUDGET, seed=seed, options=options)
    return result.simulations_to_falsification or BUDGET + 1


@pytest.mark.parametrize(
    ("method", "options"),
    [
        ("montecarlo", None),
        ("cross-entropy", None),
        ("cross-entropy", {"family": "piecewise"}),
        ("cross-entropy", {"family": "gaussian"}),
        ("cross-entropy", {"keep_elite": False}),
    ],
)
def test_guided_falsifiers_beat_uniform_on_a_planted_region(bowl_problem, method, options):
    # The region is a 4-ball of radius 0.1 in the initial states (volume 4.9e-4 of their
    # box): uniform sampling needs ~2000 simulations on average (median 1082 over these seeds).
    seeds = range(5)
    guided = np.median([sims_needed(bowl_problem, method, s, options) for s in seeds])
    uniform = np.median([sims_needed(bowl_problem, "uniform", s) for s in seeds])
    assert guided <= BUDGET
    assert guided < uniform / 2


@pytest.mark.parametrize("method", METHODS)
def test_uniform_region_is_found_by_every_method(method):
    # A violation region covering a quarter of the box: everyone finds it fast.
    system = Bowl([0.0, 0.0, 0.0, 0.0])
    from mtlfalsify.falsify.space import InputSignal, SearchSpace

    space = SearchSpace(
        {f"x{j}": (0.0, 1.0) for j in range(4)},
        {"u": InputSignal((0.0, 1.0), 2, "linear")},
        horizon=1.0,
        dt=0.5,
    )
    result = falsify(system, AlwaysAbove(0.5), space, method=method, budget=500, seed=0)
    assert result.falsified
    assert result.robustness < 0
    assert result.simulations_to_falsification <= result.simulations <= 500


@pytest.mark.parametrize("method", METHODS)
def test_deterministic_per_seed(bowl_problem, method):
    system, spec, space = bowl_problem
    runs = [falsify(system, spec, space, method=method, budget=300, seed=s) for s in (7, 7, 8)]
    assert runs[0].history == runs[1].history or _same_history(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0].point, runs[1].point)
    assert not np.array_equal(runs[0].point, runs[2].point)


def _same_history(a, b):
    return [(r.simulations, r.round_min) for r in a.history] == [
        (r.simulations, r.round_min) for r in b.history
    ]


@pytest.mark.parametrize("method", METHODS)
def test_ask_tell_sequence_is_reproducible(method):
    def proposals(seed):
        opt = make_falsifier(method, seed=seed)
        opt.reset(dim=3)
        out = []
        for _ in range(5):
            pts = opt.ask(opt.batch_size)
            out.append(pts)
            opt.tell(pts, (pts**2).sum(axis=1) - 0.01)
        return np.concatenate(out)

    a, b = proposals(3), proposals(3)
    np.testing.assert_array_equal(a, b)
    assert ((a >= 0) & (a <= 1)).all()
    # a Generator seed is accepted too
    opt = make_falsifier(method, seed=np.random.default_rng(3))
    opt.reset(dim=3)
    assert opt.ask(4).shape == (4, 3)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(METHODS), st.floats(-0.5, 1.5), st.integers(0, 1000))
def test_falsified_exactly_when_robustness_is_negative(method, level, seed):
    # G (y >= level) on the bowl: y >= 0 everywhere, so levels <= 0 can never be violated.
    system = Bowl([0.5, 0.5, 0.5, 0.5])
    from mtlfalsify.falsify.space import InputSignal, SearchSpace

    space = SearchSpace(
        {f"x{j}": (0.0, 1.0) for j in range(4)},
        {"u": InputSignal((0.0, 1.0), 2, "constant")},
        horizon=1.0,
        dt=0.5,
    )
    spec = AlwaysAbove(level)
    result = falsify(system, spec, space, method=method, budget=120, seed=seed)
    assert result.falsified == (result.robustness < 0)
    if level <= 0:
        assert not result.falsified
    # the reported robustness is the spec's value on the reported trace
    assert spec.robustness(result.trace) == pytest.approx(result.robustness)
    # and on a fresh simulation of the reported point
    x0, inputs = space.decode(result.point)
    assert spec.robustness(system.simulate(x0, inputs, space.times))[0] == pytest.approx(
        result.robustness
    )


def test_stop_on_falsification_false_spends_the_budget(bowl_problem):
    system, _, space = bowl_problem
    easy = AlwaysAbove(0.5)
    first = falsify(system, easy, space, method="cross-entropy", budget=400, seed=0)
    full = falsify(
        system, easy, space, method="cross-entropy", budget=400, seed=0, stop_on_falsification=False
    )
    assert first.simulations < 400
    assert full.simulations == 400
    assert full.robustness <= first.robustness
    assert full.simulations_to_falsification == first.simulations_to_falsification
    # round 1 is the corner phase: m = 5 groups (4 initial states, u) give 2^5 signal corners,
    # 2 * 5 faces and 2^5 random vertices; then rounds of 50 and a partial last one
    assert [r.simulations for r in full.history] == [74, *range(124, 400, 50), 400]
    assert all(
        a.best_robustness >= b.best_robustness
        for a, b in zip(full.history, full.history[1:], strict=False)
    )


def test_progress_callback_and_timing(bowl_problem):
    system, spec, space = bowl_problem
    calls = []
    result = falsify(
        system,
        spec,
        space,
        method="uniform",
        budget=120,
        seed=0,
        progress=lambda n, b: calls.append((n, b)),
    )
    # the corner phase (74, cut to half the budget: 60), then uniform's 50 and 10 of the next
    assert [n for n, _ in calls] == [60, 110, 120]
    assert calls[-1][1] == result.robustness
    assert result.wall_time >= result.simulation_time + result.robustness_time
    assert result.falsifier_time >= 0


def test_cross_entropy_concentrates_on_the_elite():
    opt = CrossEntropy(family="mixed", seed=0)
    opt.reset(dim=2)
    for _ in range(15):
        pts = opt.ask(opt.batch_size)
        opt.tell(pts, np.abs(pts - [0.9, 0.1]).sum(axis=1))
    np.testing.assert_allclose(opt.mean, [0.9, 0.1], atol=0.05)
    assert opt.probabilities[0].argmax() == 22
    assert opt.probabilities[1].argmax() == 2
    np.testing.assert_allclose(opt.probabilities.sum(axis=1), 1.0)


def test_cross_entropy_restarts_after_patience_rounds_without_progress():
    opt = CrossEntropy(patience=3, seed=0)
    opt.reset(dim=2)
    for _ in range(10):  # flat: round 1 sets the best, every later round stalls
        pts = opt.ask(opt.batch_size)
        opt.tell(pts, np.ones(len(pts)))
    assert opt.restart_rounds == [4, 7, 10]
    np.testing.assert_array_equal(opt.probabilities, 1 / 25)  # the first round's families
    assert opt._elite.size == 0
    for patience in (0, 3):  # steady progress, or patience 0: never
        opt = CrossEntropy(patience=patience, seed=0)
        opt.reset(dim=2)
        for i in range(10):
            pts = opt.ask(opt.batch_size)
            opt.tell(pts, np.full(len(pts), 1.0 - i if patience else 1.0))
        assert opt.restart_rounds == []


def test_cross_entropy_elite_prefers_the_new_round_on_ties():
    opt = CrossEntropy(samples=20, elite_fraction=0.25, patience=0, seed=0)
    opt.reset(dim=3)
    for _ in range(3):  # flat: the elite is the newest round's first 5, never the first round's
        pts = opt.ask(opt.batch_size)
        opt.tell(pts, np.zeros(len(pts)))
        np.testing.assert_array_equal(opt._elite, pts[:5])


def test_cross_entropy_samples_bounds_or_uniform_after_a_flat_round():
    opt = CrossEntropy(family="piecewise", samples=400, patience=0, seed=0)
    opt.reset(dim=8)
    first = opt.ask(opt.batch_size)
    assert not np.isin(first, [0.0, 1.0]).any()  # the first round is uniform
    opt.tell(first, np.full(len(first), 0.5))  # flat: nothing to rank
    flat_next = opt.ask(opt.batch_size)
    at_bound = np.isin(flat_next, [0.0, 1.0])
    # 3200 coordinates, each at a bound with probability 1/2 (sd 0.009), 0 or 1 alike
    assert abs(at_bound.mean() - 0.5) < 0.05
    assert abs((flat_next[at_bound] == 1.0).mean() - 0.5) < 0.05
    assert ((flat_next > 0) & (flat_next < 1)).sum() == (~at_bound).sum()
    # a round with a spread is fitted and sampled as before: piecewise cells, never a bound
    opt.tell(flat_next, np.abs(flat_next - 0.5).sum(axis=1))
    assert not np.isin(opt.ask(opt.batch_size), [0.0, 1.0]).any()
    # the old elite counts: a round tied with it is flat, one below it is not
    opt.tell(opt.ask(opt.batch_size), np.full(opt.batch_size, float(opt._elite_rho.min())))
    assert np.isin(opt.ask(opt.batch_size), [0.0, 1.0]).mean() > 0.4
    off = CrossEntropy(family="piecewise", samples=400, vertex_probability=0.0, seed=0)
    off.reset(dim=8)
    off.tell(off.ask(off.batch_size), np.full(off.batch_size, 0.5))
    assert not np.isin(off.ask(off.batch_size), [0.0, 1.0]).any()


def _needle_hits(options, seed, rounds=200):
    """Points of a needle sampled in ``rounds`` rounds on a flat +1 landscape, flat rounds."""
    opt = CrossEntropy(**options, seed=seed)
    opt.reset(dim=4)
    hits = flat = 0
    for _ in range(rounds):
        x = opt.ask(opt.batch_size)
        flat += opt._flat
        # x0 = 1, x1 = 0, x2 = 1 exactly, x3 in (0.2, 0.6): measure zero for a density
        needle = (x[:, 0] == 1) & (x[:, 1] == 0) & (x[:, 2] == 1) & (abs(x[:, 3] - 0.4) < 0.2)
        hits += int(needle.sum())
        opt.tell(x, np.ones(len(x)))  # a needle point's -1 is never told: the count stays flat
    return hits, flat


def test_cross_entropy_finds_a_needle_at_the_faces_of_a_flat_landscape():
    # every round but the first after a (re)start is flat: 200 - 20 (patience 10: a restart
    # every 10 stalled rounds); per sample of a flat round, (1/4)^3 * (1/2) * 0.4 = 1/320 of
    # the needle, so 9000 / 320 = 28.1 hits expected (Poisson sd 5.3); the mixed family's fit
    # alone reaches the faces only by clipping its Gaussian
    for seed in range(3):
        hits, flat = _needle_hits({}, seed)
        assert flat == 180
        assert 12 <= hits <= 45
        assert _needle_hits({"vertex_probability": 0.0}, seed)[0] <= 2


def test_montecarlo_accepts_downhill_and_adapts():
    opt = SimulatedAnnealing(chains=5, adapt_every=10, seed=0)
    opt.reset(dim=2)
    start = opt.ask(5)
    opt.tell(start, np.arange(5.0))
    assert opt._beta > 0
    moves = opt.ask(5)
    assert np.linalg.norm(moves - start, axis=1).max() <= 0.5 + 1e-12  # within the step
    opt.tell(moves, np.full(5, -10.0))  # all downhill: all accepted
    np.testing.assert_array_equal(opt._x, moves)
    beta_before = opt._beta
    for _ in range(2):
        pts = opt.ask(5)
        opt.tell(pts, np.full(5, -10.0))  # flat: accept everything -> colder, longer steps
    assert opt._beta > beta_before


@pytest.mark.parametrize(
    ("cls", "kwargs", "message"),
    [
        (UniformRandom, {"samples": 0}, "samples"),
        (SimulatedAnnealing, {"chains": 0}, "chains"),
        (SimulatedAnnealing, {"target_acceptance": 1.5}, "target_acceptance"),
        (CrossEntropy, {"family": "beta"}, "unknown family"),
        (CrossEntropy, {"smoothing": 1.0}, "smoothing"),
        (CrossEntropy, {"elite_fraction": 0.0}, "elite_fraction"),
        (CrossEntropy, {"patience": -1}, "patience must be an integer"),
        (CrossEntropy, {"patience": 2.5}, "patience must be an integer"),
        (CrossEntropy, {"patience": True}, "patience must be an integer"),
        (CrossEntropy, {"vertex_probability": 1.5}, "vertex_probability"),
        (CrossEntropy, {"vertex_probability": -0.1}, "vertex_probability"),
    ],
)
def test_bad_parameters_fail_at_reset_not_in_the_constructor(cls, kwargs, message):
    opt = cls(**kwargs)  # constructors only store parameters
    with pytest.raises(ConfigError, match=message):
        opt.reset(dim=2)


def test_tell_validates_its_input():
    opt = UniformRandom()
    opt.reset(dim=2)
    with pytest.raises(ConfigError, match="NaN"):
        opt.tell(np.zeros((2, 2)), [0.0, np.nan])
    with pytest.raises(ConfigError, match="points"):
        opt.tell(np.zeros((2, 3)), [0.0, 1.0])


def test_registry_names_and_suggestions(monkeypatch):
    builtins = sorted(registry.BUILTIN_FALSIFIERS)  # built-ins first, sorted
    assert registry.available_falsifiers()[: len(builtins)] == builtins
    assert {"cross-entropy", "montecarlo", "uniform"} <= set(builtins)
    with pytest.raises(UnknownNameError, match="did you mean 'cross-entropy'"):
        registry.get_falsifier("cross_entropy")
    with pytest.raises(ConfigError, match="did you mean 'samples'"):
        make_falsifier("uniform", {"sample": 3})


class PluginFalsifier(UniformRandom):
    name = "plugin-random"


def test_entry_point_plugins_are_loaded_lazily(monkeypatch):
    class EP:
        def __init__(self, name, target):
            self.name, self.value, self._target = name, f"tests:{name}", target

        def load(self):
            if isinstance(self._target, Exception):
                raise self._target
            return self._target

    eps = [EP("plugin-random", PluginFalsifier), EP("broken", ImportError("nope")), EP("bad", int)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    assert "plugin-random" in registry.available_falsifiers()
    assert registry.get_falsifier("plugin-random") is PluginFalsifier
    assert isinstance(make_falsifier("plugin-random", seed=1), Falsifier)
    with pytest.raises(ConfigError, match="failed to load"):
        registry.get_falsifier("broken")
    with pytest.raises(ConfigError, match="not a Falsifier"):
        registry.get_falsifier("bad")


def test_falsify_rejects_bad_arguments(bowl_problem):
    system, spec, space = bowl_problem
    with pytest.raises(ConfigError, match="budget"):
        falsify(system, spec, space, budget=0)
    with pytest.raises(ConfigError, match="instance"):
        falsify(system, spec, space, method=UniformRandom(), options={"samples": 3})
    with pytest.raises(UnknownNameError):
        falsify(system, spec, space, method="annealing")

    class NaNSpec(AlwaysAbove):
        def robustness(self, trace):
            return np.full(trace.batch_size, np.nan)

    with pytest.raises(ConfigError, match="NaN"):
        falsify(system, NaNSpec(0), space, budget=10)
    with pytest.raises(ConfigError, match="Trace"):
        falsify(type("S", (), {"simulate": lambda self, *a: {}})(), spec, space, budget=10)


def test_instance_method_reuses_and_seed_overrides(bowl_problem):
    system, spec, space = bowl_problem
    opt = CrossEntropy(samples=20, seed=123)
    a = falsify(system, spec, space, method=opt, budget=100, seed=5)
    b = falsify(
        system, spec, space, method="cross-entropy", budget=100, seed=5, options={"samples": 20}
    )
    np.testing.assert_array_equal(a.point, b.point)
    assert a.method == "cross-entropy"
    assert a.options["samples"] == 20
