"""The gradient falsifier: planted violations, exact reporting, determinism, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

from mtlfalsify import Trace, parse  # noqa: E402
from mtlfalsify.errors import ConfigError  # noqa: E402
from mtlfalsify.falsify import InputSignal, SearchSpace, falsify, make_falsifier  # noqa: E402
from mtlfalsify.torch import TensorTrace  # noqa: E402
from mtlfalsify.torch.space import decode  # noqa: E402


class Tank:
    """A leaky tank ``h' = u - k h`` (Euler, dt = 0.1): differentiable in u and k."""

    def _run(self, x0, inputs, times, lib):
        u, k = inputs["u"], x0["k"]
        h = [x0["h0"]]
        for j in range(len(times) - 1):
            h.append(h[-1] + 0.1 * (u[:, j] - k * h[-1]))
        return lib.stack(h, 1)

    def simulate(self, x0, inputs, times):
        return Trace(times, {"h": self._run(x0, inputs, times, np)})

    def simulate_torch(self, x0, inputs, times):
        return TensorTrace(times, {"h": self._run(x0, inputs, times, torch)})


SPACE = SearchSpace(
    {"h0": (0.0, 1.0), "k": (0.5, 2.0)},
    {"u": InputSignal((0.0, 1.0), 5, "pchip")},
    horizon=5.0,
    dt=0.1,
)


def test_simulate_torch_equals_simulate():
    points = np.random.default_rng(0).random((4, SPACE.dim))
    x0, inputs = SPACE.decode(points)
    tx0, tinputs = decode(SPACE, torch.tensor(points))
    expected = Tank().simulate(x0, inputs, SPACE.times)["h"]
    np.testing.assert_array_equal(Tank().simulate_torch(tx0, tinputs, SPACE.times)["h"], expected)


@pytest.mark.parametrize("gradient", ["exact", "logsumexp"])
def test_finds_a_planted_violation_in_few_simulations(gradient):
    spec = parse("G (h < 0.9)")  # needs a full tank: high inflow, slow leak
    result = falsify(
        Tank(),
        spec,
        SPACE,
        method="gradient",
        budget=60,
        seed=1,
        options={"gradient": gradient, "learning_rate": 0.1},
    )
    assert result.falsified
    assert result.robustness < 0
    assert result.simulations <= 60
    rho = spec.robustness(Tank().simulate(*SPACE.decode(result.point), SPACE.times))
    assert float(rho[0]) == result.robustness  # reported robustness is the numpy engine's


@settings(max_examples=8, deadline=None)
@given(threshold=st.floats(0.2, 3.0), seed=st.integers(0, 100))
def test_never_falsified_with_nonnegative_robustness(threshold, seed):
    spec = parse(f"G (h < {threshold})")
    result = falsify(
        Tank(),
        spec,
        SPACE,
        method="gradient",
        budget=12,
        seed=seed,
        options={"chains": 3, "patience": 2},
    )
    assert result.falsified == (result.robustness < 0)
    rho = spec.robustness(Tank().simulate(*SPACE.decode(result.point), SPACE.times))
    assert float(rho[0]) == result.robustness


def test_deterministic_per_seed():
    spec = parse("G (h < 2.5)")  # unreachable: the run spends its budget (restarts included)
    runs = [
        falsify(
            Tank(),
            spec,
            SPACE,
            method="gradient",
            budget=30,
            seed=7,
            options={"chains": 2, "patience": 3, "init": "cross-entropy", "init_samples": 6},
        )
        for _ in range(2)
    ]
    assert not runs[0].falsified
    np.testing.assert_array_equal(runs[0].point, runs[1].point)
    assert [r.best_robustness for r in runs[0].history] == [
        r.best_robustness for r in runs[1].history
    ]


def test_a_system_without_simulate_torch_is_a_config_error():
    class Plain:
        simulate = Tank.simulate
        _run = Tank._run

    with pytest.raises(ConfigError, match=r"simulate_torch.*e\.g\. cross-entropy"):
        falsify(Plain(), parse("G (h < 0.9)"), SPACE, method="gradient", budget=5)


def test_a_built_in_without_simulate_torch_names_its_differentiable_variant():
    from mtlfalsify.systems import ChasingCars

    system = ChasingCars()
    spec = parse("G (y2 - y1 > 0)")
    with pytest.raises(ConfigError, match="chasing_cars_adjoint:DifferentiableChasingCars"):
        falsify(system, spec, system.default_search_space(), method="gradient", budget=5)


def test_bad_options_are_config_errors():
    with pytest.raises(ConfigError, match="init"):
        falsify(
            Tank(),
            parse("G (h < 0.9)"),
            SPACE,
            method="gradient",
            budget=5,
            options={"init": "sobol"},
        )


def test_line_search_proposes_the_projection_arc():
    # After the start (one point, its gradient taken), the next round is the arc
    # P(x - 2^-j g / |g|_inf), j = 0..n-1, clipped into the box, with g the torch gradient.
    from mtlfalsify.falsify.gradient import GradientDescent
    from mtlfalsify.torch import TorchMonitor

    spec = parse("G (h < 0.9)")
    falsifier = GradientDescent(line_search=3, seed=4)
    falsifier.reset(SPACE.dim)
    falsifier.bind(Tank(), spec, SPACE)
    start = falsifier.ask(falsifier.batch_size)
    assert start.shape == (1, SPACE.dim)
    rho = spec.robustness(Tank().simulate(*SPACE.decode(start), SPACE.times))
    falsifier.tell(start, rho)
    x = torch.tensor(start, requires_grad=True)
    TorchMonitor(spec.formula).robustness(Tank().simulate_torch(*decode(SPACE, x), SPACE.times))[
        0
    ].backward()
    direction = x.grad.numpy()[0] / np.abs(x.grad.numpy()).max()
    assert falsifier.batch_size == 3
    arc = falsifier.ask(3)
    expected = np.clip(start[0] - np.array([1.0, 0.5, 0.25])[:, None] * direction, 0.0, 1.0)
    np.testing.assert_array_equal(arc, expected)


def test_line_search_finds_a_planted_violation_deterministically():
    spec = parse("G (h < 0.9)")
    runs = [
        falsify(
            Tank(), spec, SPACE, method="gradient", budget=40, seed=2, options={"line_search": 3}
        )
        for _ in range(2)
    ]
    assert runs[0].falsified
    assert runs[0].robustness < 0
    rho = spec.robustness(Tank().simulate(*SPACE.decode(runs[0].point), SPACE.times))
    assert float(rho[0]) == runs[0].robustness
    np.testing.assert_array_equal(runs[0].point, runs[1].point)
    assert runs[0].simulations_to_falsification == runs[1].simulations_to_falsification


@settings(max_examples=6, deadline=None)
@given(threshold=st.floats(0.2, 3.0), seed=st.integers(0, 100), chains=st.integers(1, 2))
def test_line_search_never_falsified_with_nonnegative_robustness(threshold, seed, chains):
    spec = parse(f"G (h < {threshold})")
    options = {"line_search": 3, "patience": 1, "chains": chains}
    result = falsify(Tank(), spec, SPACE, method="gradient", budget=11, seed=seed, options=options)
    assert result.simulations <= 11  # a truncated last arc is handled
    assert result.falsified == (result.robustness < 0)
    rho = spec.robustness(Tank().simulate(*SPACE.decode(result.point), SPACE.times))
    assert float(rho[0]) == result.robustness


def test_bad_line_search_is_a_config_error():
    with pytest.raises(ConfigError, match="line_search"):
        falsify(
            Tank(),
            parse("G (h < 0.9)"),
            SPACE,
            method="gradient",
            budget=5,
            options={"line_search": -1},
        )


def test_first_step_sets_the_first_arc_after_a_start():
    # with first_step s the arc after the start is P(x - s 2^-j g / |g|_inf)
    from mtlfalsify.falsify.gradient import GradientDescent
    from mtlfalsify.torch import TorchMonitor

    spec = parse("G (h < 0.9)")
    falsifier = GradientDescent(line_search=3, first_step=0.25, seed=4)
    falsifier.reset(SPACE.dim)
    falsifier.bind(Tank(), spec, SPACE)
    start = falsifier.ask(falsifier.batch_size)
    falsifier.tell(start, spec.robustness(Tank().simulate(*SPACE.decode(start), SPACE.times)))
    x = torch.tensor(start, requires_grad=True)
    TorchMonitor(spec.formula).robustness(Tank().simulate_torch(*decode(SPACE, x), SPACE.times))[
        0
    ].backward()
    direction = x.grad.numpy()[0] / np.abs(x.grad.numpy()).max()
    expected = np.clip(start[0] - np.array([0.25, 0.125, 0.0625])[:, None] * direction, 0, 1)
    np.testing.assert_array_equal(falsifier.ask(3), expected)


class CountingTank(Tank):
    """A Tank that records the batch size of every ``simulate_torch`` call."""

    def __init__(self):
        self.rows = []

    def simulate_torch(self, x0, inputs, times):
        self.rows.append(len(x0["k"]))
        return super().simulate_torch(x0, inputs, times)


def test_line_search_takes_one_gradient_per_chain_that_moved():
    # an arc's points are simulated (numpy) only; the point a chain moves to gets its gradient
    system = CountingTank()
    options = {"line_search": 5, "chains": 3, "patience": 50}
    result = falsify(
        system, parse("G (h < 2.5)"), SPACE, method="gradient", budget=48, seed=3, options=options
    )
    assert result.simulations == 48  # 3 starts + 3 arcs of 5 per round
    assert all(rows <= 3 for rows in system.rows)
    assert sum(system.rows) < 48 / 2


def test_cross_entropy_seeded_line_search_deepens_the_warmup():
    # The depth setting of the benchmark (a): after 20 cross-entropy simulations the chains
    # polish the best warm-up points; the result is deeper than the warm-up and than
    # cross-entropy alone with the same budget (the tank is smooth: the gradient leads).
    spec = parse("G (h < 0.5)")
    options = {
        "init": "cross-entropy",
        "init_samples": 20,
        "chains": 2,
        "line_search": 4,
        "first_step": 0.1,
        "patience": 4,
    }
    deep = falsify(
        Tank(), spec, SPACE, method="gradient", budget=60, seed=5, options=options,
        stop_on_falsification=False,
    )  # fmt: skip
    ce = falsify(
        Tank(), spec, SPACE, method="cross-entropy", budget=60, seed=5,
        options={"samples": 10}, stop_on_falsification=False, corners=0,  # as gradient's
    )  # fmt: skip
    warmup = min(h.best_robustness for h in deep.history if h.simulations <= 20)
    assert deep.robustness < warmup - 0.05
    assert deep.robustness < ce.robustness
    rho = spec.robustness(Tank().simulate(*SPACE.decode(deep.point), SPACE.times))
    assert float(rho[0]) == deep.robustness


@settings(max_examples=6, deadline=None)
@given(threshold=st.floats(0.2, 3.0), seed=st.integers(0, 100), first=st.floats(1e-3, 1.0))
def test_seeded_line_search_is_exact_and_deterministic(threshold, seed, first):
    spec = parse(f"G (h < {threshold})")
    options = {
        "init": "cross-entropy",
        "init_samples": 5,
        "chains": 2,
        "line_search": 3,
        "first_step": first,
        "patience": 2,
    }
    runs = [
        falsify(Tank(), spec, SPACE, method="gradient", budget=17, seed=seed, options=options)
        for _ in range(2)
    ]
    result = runs[0]
    assert result.falsified == (result.robustness < 0)
    rho = spec.robustness(Tank().simulate(*SPACE.decode(result.point), SPACE.times))
    assert float(rho[0]) == result.robustness
    np.testing.assert_array_equal(result.point, runs[1].point)
    assert result.simulations_to_falsification == runs[1].simulations_to_falsification


@pytest.mark.parametrize("first_step", [0.0, 1.5, -1.0])
def test_bad_first_step_is_a_config_error(first_step):
    with pytest.raises(ConfigError, match="first_step"):
        falsify(
            Tank(), parse("G (h < 0.9)"), SPACE, method="gradient", budget=5,
            options={"line_search": 2, "first_step": first_step},
        )  # fmt: skip


def test_cross_entropy_warmup_proposes_cross_entropys_own_points():
    # docs/differentiable.md (a): the depth setting's first init_samples simulations are the
    # registry's cross-entropy run with the same seed, point for point
    spec = parse("G (h < 2.5)")
    seeded, plain = [], []
    options = {"init": "cross-entropy", "init_samples": 100, "chains": 2, "line_search": 2}
    falsify(
        Tank(), spec, SPACE, method="gradient", budget=110, seed=3, options=options,
        stop_on_falsification=False, on_round=lambda r: seeded.append(r.points),
    )  # fmt: skip
    falsify(
        Tank(), spec, SPACE, method="cross-entropy", budget=100, seed=3, corners=0,  # as gradient's
        stop_on_falsification=False, on_round=lambda r: plain.append(r.points),
    )  # fmt: skip
    np.testing.assert_array_equal(np.concatenate(seeded)[:100], np.concatenate(plain))


ALONGSIDE = {
    "init": "cross-entropy",
    "init_samples": 50,  # whole rounds of cross-entropy's 50
    "chains": 2,
    "line_search": 3,
    "first_step": 0.1,
    "patience": 2,
    "alongside": True,
}


def _rows(points):
    return {row.tobytes() for row in np.concatenate(points)}


def test_alongside_samples_are_cross_entropys_own_points():
    # sampling alongside tells cross-entropy only its own samples, so it proposes exactly the
    # points of the registry's cross-entropy run with the same seed, warm-up and after
    spec = parse("G (h < 2.5)")
    seeded, plain = [], []
    polisher = make_falsifier("gradient", ALONGSIDE, seed=3)
    falsify(
        Tank(), spec, SPACE, method=polisher, budget=200, seed=3,
        stop_on_falsification=False, on_round=lambda r: seeded.append(r.points),
    )  # fmt: skip
    sampled, _ = polisher.sampled
    assert sampled > 50 + 50  # cross-entropy's rounds went on after the warm-up
    falsify(
        Tank(), spec, SPACE, method="cross-entropy", budget=sampled, seed=3, corners=0,
        stop_on_falsification=False, on_round=lambda r: plain.append(r.points),
    )  # fmt: skip
    assert _rows(plain) <= _rows(seeded)
    # every other point is an arc point: sum(arcs) = 200 - sampled
    assert len(_rows(seeded) - _rows(plain)) <= 200 - sampled


def test_alongside_chains_start_from_the_warmup_without_resimulating_it():
    history = falsify(
        Tank(), parse("G (h < 2.5)"), SPACE, method="gradient", budget=50 + 2 * (2 * 3 + 50),
        seed=1, options=ALONGSIDE, stop_on_falsification=False,
    ).history  # fmt: skip
    sizes = np.diff([0] + [h.simulations for h in history])
    # the warm-up's round of 50, then two arcs of 3 plus cross-entropy's 50, twice
    assert sizes.tolist() == [50, 56, 56]


def test_alongside_a_deeper_sample_takes_over_the_worst_chain():
    spec = parse("G (h < 2.5)")
    polisher = make_falsifier("gradient", {**ALONGSIDE, "chains": 1}, seed=0)
    polisher.reset(SPACE.dim, 0)
    polisher.bind(Tank(), spec, SPACE)

    def simulate(points):
        return spec.robustness(Tank().simulate(*SPACE.decode(points), SPACE.times))

    while polisher.sampled[0] < 50:  # the warm-up
        points = polisher.ask(polisher.batch_size)
        polisher.tell(points, simulate(points))
    points = polisher.ask(polisher.batch_size)
    assert len(points) == 3 + 50  # one chain's arc, then cross-entropy's samples
    rho = simulate(points)
    planted = points[3 + 17]
    rho[3 + 17] = -100.0  # a sample deeper than the chain
    polisher.tell(points, rho)
    arc = polisher.ask(polisher.batch_size)[:3]
    # the chain moved to the planted sample: its arc is x - alpha g / |g|_inf, alpha <= 0.1
    assert np.abs(arc - planted).max() <= 0.1 + 1e-12
    assert not np.array_equal(arc[0], planted)
    assert polisher.sampled == (50 + 50, -100.0)


def test_alongside_stalled_chains_idle_until_a_deeper_sample():
    # h < 2.5 is unreachable: the chains polish their starts to the box corner where h
    # peaks, stall, and (no sample is deeper than the corner) propose no more arcs, so the
    # rounds shrink to one chain's arc plus cross-entropy's 50, then to its 50 alone
    history = falsify(
        Tank(), parse("G (h < 2.5)"), SPACE, method="gradient", budget=2000, seed=1,
        options=ALONGSIDE, stop_on_falsification=False,
    ).history  # fmt: skip
    sizes = np.diff([0] + [h.simulations for h in history])[:-1].tolist()
    assert sizes[:2] == [50, 56]
    assert 53 in sizes
    assert sizes[-1] == 50
    assert sizes.index(53) < sizes.index(50, 1)


@settings(max_examples=6, deadline=None)
@given(threshold=st.floats(0.2, 3.0), seed=st.integers(0, 100), budget=st.integers(1, 160))
def test_alongside_is_exact_and_deterministic(threshold, seed, budget):
    spec = parse(f"G (h < {threshold})")
    runs = [
        falsify(Tank(), spec, SPACE, method="gradient", budget=budget, seed=seed,
                options=ALONGSIDE, stop_on_falsification=False)
        for _ in range(2)
    ]  # fmt: skip
    result = runs[0]
    assert result.simulations == budget
    assert result.falsified == (result.robustness < 0)
    rho = spec.robustness(Tank().simulate(*SPACE.decode(result.point), SPACE.times))
    assert float(rho[0]) == result.robustness
    np.testing.assert_array_equal(result.point, runs[1].point)


def test_alongside_polishing_goes_below_its_samples():
    # the tank is smooth: the chains descend below the best of cross-entropy's samples
    # (with 150 samples cross-entropy has not yet reached the corner where h peaks)
    polisher = make_falsifier("gradient", ALONGSIDE, seed=0)
    result = falsify(
        Tank(), parse("G (h < 0.5)"), SPACE, method=polisher, budget=50 + 2 * 56, seed=0,
        stop_on_falsification=False,
    )  # fmt: skip
    assert polisher.sampled[0] == 150
    assert result.robustness < polisher.sampled[1] - 0.02


@pytest.mark.parametrize(
    "options",
    [
        {"alongside": True, "line_search": 3},  # no cross-entropy warm-up
        {"alongside": True, "init": "cross-entropy", "init_samples": 5},  # Adam
        {"alongside": "yes", "init": "cross-entropy", "line_search": 3},
    ],
)
def test_bad_alongside_is_a_config_error(options):
    with pytest.raises(ConfigError, match="alongside"):
        falsify(Tank(), parse("G (h < 0.9)"), SPACE, method="gradient", budget=5, options=options)
