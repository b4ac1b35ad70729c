"""The portfolio falsifier (mtlfalsify/falsify/portfolio.py): schedule, seeds, budget, options."""

import json

import numpy as np
import pytest

from mtlfalsify import cli
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import falsify, make_falsifier
from mtlfalsify.falsify.base import Falsifier
from mtlfalsify.falsify.portfolio import Portfolio
from mtlfalsify.falsify.registry import BUILTIN_FALSIFIERS, get_falsifier, parse_method
from mtlfalsify.resources import SPECS_DIR

# members that need no optional package
PLAIN = ["uniform", "cross-entropy:samples=20"]


def drive(falsifier, objective, rounds, dim=3):
    """``rounds`` ask/tell rounds of ``objective`` (points -> robustness); the points asked."""
    falsifier.reset(dim)
    asked = []
    for _ in range(rounds):
        points = falsifier.ask(falsifier.batch_size)
        asked.append(points)
        falsifier.tell(points, objective(points))
    return asked


def distance(points):
    return np.linalg.norm(points - 0.3, axis=1)


class Fixed(Falsifier):
    """Proposes the corner (1, ..., 1) over and over: it can never make progress."""

    name = "fixed-stub"

    def __init__(self, *, seed=0):
        super().__init__(seed=seed)

    @property
    def batch_size(self):
        return 10

    def _start(self):
        pass

    def ask(self, n):
        return np.ones((n, self.dim))

    def tell(self, points, robustness):
        pass


class Restarting(Fixed):
    """Proposes the target (0.3, ...) and the far corner in turn, as a search that restarts."""

    name = "restarting-stub"

    def _start(self):
        self.rounds = 0

    def ask(self, n):
        self.rounds += 1
        return np.full((n, self.dim), 0.3 if self.rounds % 2 else 1.0)


@pytest.fixture
def fixed_stub(monkeypatch):
    monkeypatch.setitem(BUILTIN_FALSIFIERS, "fixed-stub", Fixed)
    monkeypatch.setitem(BUILTIN_FALSIFIERS, "restarting-stub", Restarting)


def test_registered_under_its_name():
    assert get_falsifier("portfolio") is Portfolio
    assert Portfolio.corners_by_default
    assert not Portfolio.needs_gradients


def test_same_seed_same_proposals_and_another_seed_others():
    runs = [drive(Portfolio(members=PLAIN, seed=s), distance, 12) for s in (4, 4, 5)]
    assert all(np.array_equal(a, b) for a, b in zip(runs[0], runs[1], strict=True))
    assert not np.array_equal(runs[0][0], runs[2][0])


def test_member_seeds_come_from_the_portfolios_generator():
    # the members are reset with integers drawn from default_rng(seed), one per member
    p = Portfolio(members=PLAIN, seed=7)
    first = drive(p, distance, 1)[0]
    seeds = np.random.default_rng(7).integers(2**63 - 1, size=2)
    alone = make_falsifier("uniform", seed=int(seeds[0]))
    alone.reset(3)
    assert np.array_equal(first, alone.ask(50))


def test_warmup_gives_every_member_rounds_in_turn_before_the_ranking(fixed_stub):
    p = Portfolio(members=["fixed-stub", "cross-entropy:samples=20"], seed=0)
    drive(p, distance, 8)
    # 50 simulations each, the member with fewer first (the first in order on ties): rounds of
    # 10 and 20 until both have 50, then cross-entropy, which is nearer (0.3, 0.3, 0.3)
    assert p.choices == [0, 1, 0, 0, 1, 0, 0, 1]
    assert p.spent == [50, 60]
    assert p.levels[1] < p.levels[0] == pytest.approx(np.sqrt(3) * 0.7)
    assert p.batch_size == 20


def test_the_improving_member_takes_the_rounds_and_the_other_keeps_its_floor(fixed_stub):
    # the stub proposes a corner forever (distance 1.21); cross-entropy descends toward 0.3
    for members in (
        ["fixed-stub", "cross-entropy:samples=20"],
        ["cross-entropy:samples=20", "fixed-stub"],
    ):
        p = Portfolio(members=members, seed=3)
        drive(p, distance, 120)
        ce = members.index("cross-entropy:samples=20")
        stub = 1 - ce
        total = sum(p.spent)
        assert p.levels[ce] < p.levels[stub]
        # after the warmup the stub plays only to keep its floor (5% of the simulations)
        assert p.spent[stub] >= p.floor * total - 10
        assert p.spent[stub] <= max(p.warmup, p.floor * total) + 10
        assert p.spent[ce] > 0.9 * total


def test_the_floor_follows_the_share(fixed_stub):
    p = Portfolio(members=["cross-entropy:samples=20", "fixed-stub"], floor=0.3, seed=1)
    drive(p, distance, 200)
    total = sum(p.spent)
    assert 0.3 * total - 10 <= p.spent[1] <= 0.3 * total + 10


def test_flat_robustness_goes_to_the_first_member(fixed_stub):
    # every round ties (a flat spec): the first member plays, the others keep their floor
    p = Portfolio(members=["cross-entropy:samples=20", "fixed-stub"], seed=2)
    drive(p, lambda points: np.full(len(points), 0.5), 100)
    assert p.levels == [0.5, 0.5]
    assert p.spent[1] <= max(p.warmup, p.floor * sum(p.spent)) + 10
    assert p.choices[-1] == 0


def test_a_rank_by_quantile_not_by_the_least_value(fixed_stub):
    # one lucky point does not win the rounds: the stub's rounds hold a single point at -1 and
    # nine at 2, cross-entropy's sit at 1 (quantile 0.2 of the stub's: 2 > 1)
    def objective(points):
        if np.all(points == 1.0):
            return np.array([-1.0] + [2.0] * (len(points) - 1))
        return np.ones(len(points))

    p = Portfolio(members=["fixed-stub", "cross-entropy:samples=20"], seed=0)
    drive(p, objective, 30)
    assert p.spent[1] > p.spent[0]
    by_least = Portfolio(members=["fixed-stub", "cross-entropy:samples=20"], quantile=0, seed=0)
    drive(by_least, objective, 30)
    assert by_least.spent[0] > by_least.spent[1]


def test_a_restart_does_not_cost_a_member_its_standing(fixed_stub):
    # the stub's rounds alternate between the target (distance 0) and the far corner: its
    # level is its best round's, so it keeps the rounds through its far ones
    p = Portfolio(members=["cross-entropy:samples=20", "restarting-stub"], seed=0)
    drive(p, distance, 60)
    assert p.levels[1] == 0.0
    after_warmup = p.choices[p.choices.index(1) + 5 :]
    assert after_warmup.count(1) > 0.9 * len(after_warmup)


def test_partial_round_asks_the_playing_member_for_fewer_points():
    p = Portfolio(members=PLAIN, seed=0)
    p.reset(2)
    points = p.ask(7)
    assert points.shape == (7, 2)
    p.tell(points, distance(points))
    assert p.spent == [7, 0]


def test_tell_without_ask_is_refused():
    p = Portfolio(members=PLAIN, seed=0)
    p.reset(2)
    with pytest.raises(ConfigError, match=r"tell\(\) without a preceding ask\(\)"):
        p.tell(np.zeros((1, 2)), np.zeros(1))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"members": ["cma", "cmx"]}, r"members\[1\]: unknown falsifier 'cmx'; did you mean 'cma'"),
        ({"members": ["gradient"]}, r"members\[0\]: 'gradient' needs the system's gradients"),
        ({"members": []}, "members is empty"),
        ({"members": ["uniform", "uniform"]}, r"members\[1\]: 'uniform' is in the portfolio twice"),
        (
            {"members": ["uniform:samples=5", "uniform:samples=5"]},
            r"members\[1\]: 'uniform:samples=5' is in the portfolio twice",
        ),
        ({"members": ["portfolio"]}, "a portfolio cannot be a member of a portfolio"),
        ({"members": "uniform"}, "members must be a list of falsifier names"),
        ({"members": [3]}, r"members\[0\] must be a string"),
        ({"members": [":samples=3"]}, "names no falsifier"),
        ({"members": ["uniform:samples"]}, "needs KEY=VALUE"),
        ({"members": ["uniform:sample=3"]}, r"members\[0\]: falsifier 'uniform' has no option"),
        ({"members": ["uniform:samples=0"]}, "member 'uniform': uniform: samples must be"),
        ({"quantile": 1.5}, r"quantile must lie in \[0, 1\]"),
        ({"members": ["uniform:samples"], "floor": 0.1}, r"members\[0\]: 'uniform:samples' needs"),
        ({"floor": 0.6}, r"floor must lie in \[0, 1/2\] with 2 member\(s\)"),
        ({"warmup": -1}, "warmup must be an integer"),
        ({"warmup": True}, "option 'warmup' must be an integer"),
        ({"warmup": 2.5}, "option 'warmup' must be an integer"),
    ],
)
def test_bad_options_are_refused(options, message):
    with pytest.raises(ConfigError, match=message):
        make_falsifier("portfolio", {"members": PLAIN, **options}).reset(3)


def test_parse_method_reads_options_as_the_command_line_does():
    assert parse_method("uniform") == ("uniform", {})
    assert parse_method("cma:boundary=transform,patience=0,restarts=false") == (
        "cma",
        {"boundary": "transform", "patience": 0, "restarts": False},
    )


def test_through_falsify_the_budget_is_spent_exactly(bowl_problem):
    system, spec, space = bowl_problem
    p = Portfolio(members=PLAIN, seed=0)
    result = falsify(system, spec, space, p, budget=237, stop_on_falsification=False)
    assert result.simulations == 237
    # the corner phase (round 1) is falsify's, then every simulation is a member's
    assert sum(p.spent) == 237 - result.corners
    assert 0 < result.corners < 237
    assert [r.simulations for r in result.history][-1] == 237


def test_through_falsify_by_name_finds_the_planted_ball(bowl_problem):
    system, spec, space = bowl_problem
    result = falsify(system, spec, space, "portfolio", 1500, 0, {"members": PLAIN})
    again = falsify(system, spec, space, "portfolio", 1500, 0, {"members": PLAIN})
    assert result.falsified
    assert result.simulations_to_falsification == again.simulations_to_falsification
    assert np.array_equal(result.point, again.point)


def test_get_params_round_trip(bowl_problem):
    system, spec, space = bowl_problem
    result = falsify(system, spec, space, "portfolio", 300, 1, {"members": PLAIN, "floor": 0.1})
    assert result.method == "portfolio"
    assert result.options == {"members": PLAIN, "quantile": 0.2, "warmup": 50, "floor": 0.1}
    again = falsify(system, spec, space, "portfolio", 300, 1, result.options)
    assert np.array_equal(result.point, again.point)
    assert json.loads(json.dumps(result.to_dict()))["options"]["members"] == PLAIN


def test_default_members_are_cross_entropy_and_cma(bowl_problem):
    pytest.importorskip("cma")
    system, spec, space = bowl_problem
    p = Portfolio(seed=0)
    result = falsify(system, spec, space, p, budget=400, stop_on_falsification=False)
    assert [f.name for f in p._falsifiers] == ["cross-entropy", "cma"]
    assert result.simulations == 400
    assert all(n >= p.warmup for n in p.spent)


def falsify_cc1(members: str, budget: int, *extra: str) -> int:
    """``mtlfalsify falsify`` of ARCH-COMP CC1 by a portfolio of ``members`` (its exit code)."""
    return cli.main(
        ["falsify", "--no-progress", "--system", "chasing-cars", "--spec",
         str(SPECS_DIR / "arch" / "CC1.mtl"), "--method", "portfolio", "--option",
         f"members={members}", "--budget", str(budget), *extra]
    )  # fmt: skip


def test_command_line_portfolio_on_chasing_cars(tmp_path, capsys):
    out = tmp_path / "run"
    code = falsify_cc1(
        """["uniform","cross-entropy:samples=20"]""", 200, "--no-corners", "--out", str(out)
    )
    assert code == 1
    assert "falsified 1/1 runs" in capsys.readouterr().out
    data = json.loads((out / "result.json").read_text())
    assert data["method"] == "portfolio"
    assert data["options"]["members"] == ["uniform", "cross-entropy:samples=20"]


def test_command_line_bad_member_exits_2(capsys):
    code = falsify_cc1("""["uniform","nope"]""", 20)
    assert code == 2
    assert "members[1]: unknown falsifier 'nope'" in capsys.readouterr().err
