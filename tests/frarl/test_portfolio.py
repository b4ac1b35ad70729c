"""Issue 26.1: the portfolio adversary's members, schedules, bandit state and config keys."""

from __future__ import annotations

import json

import pytest

from frarl.portfolio import Member, Portfolio, members
from frarl.training.config import config_from_dict, load_config, save_config
from frarl.training.falsification import callback_options, clean_streak
from frarl.training.logs import append_row
from mtlfalsify.errors import ConfigError


def test_a_method_name_is_one_member_with_the_options():
    assert members("cma", {"sigma0": 0.2}) == [Member("cma", {"sigma0": 0.2})]


def test_a_list_holds_names_and_mappings_with_their_own_options():
    got = members(["uniform", {"name": "cross-entropy", "options": {"samples": 20}}])
    assert got == [Member("uniform"), Member("cross-entropy", {"samples": 20})]


@pytest.mark.parametrize(
    ("method", "options", "message"),
    [
        ([], None, "empty list"),
        (["cross-entrpy"], None, r"method\[0\]: unknown falsifier.*did you mean 'cross-entropy'"),
        (
            ["uniform", "uniform"],
            None,
            r"method\[1\]: falsifier 'uniform' is in the portfolio twice",
        ),
        (["uniform"], {"samples": 3}, "options apply to a single method"),
        ([{"nam": "uniform"}], None, r"method\[0\] has unknown keys \['nam'\]"),
        ([3], None, r"method\[0\] must be a falsifier name or a mapping"),
        ([{"name": "uniform", "options": 3}], None, r"method\[0\]\.options must be a mapping"),
        (3, None, "method must be a falsifier name or a list"),
    ],
)
def test_a_bad_portfolio_is_refused(method, options, message):
    with pytest.raises(ConfigError, match=message):
        members(method, options)


def test_an_unknown_schedule_is_refused_with_a_suggestion():
    with pytest.raises(ConfigError, match="did you mean 'bandit'"):
        Portfolio([Member("uniform")], "bandt")


def test_round_robin_takes_the_members_in_turn_and_all_takes_every_one():
    three = [Member("uniform"), Member("cross-entropy"), Member("cma")]
    assert [Portfolio(three).choose(r) for r in range(4)] == [[0], [1], [2], [0]]
    assert Portfolio(three, "all").choose(7) == [0, 1, 2]


def test_round_robin_over_spaces_takes_every_falsifier_space_pair_in_turn():
    two = [Member("uniform"), Member("cma")]
    p = Portfolio(two, spaces=2)
    pairs = [(p.choose(r)[0], p.space(r)) for r in range(8)]
    assert pairs[:4] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert pairs[4:] == pairs[:4]
    three = Portfolio([*two, Member("cross-entropy")], spaces=3)
    assert {(three.choose(r)[0], three.space(r)) for r in range(9)} == {
        (i, s) for i in range(3) for s in range(3)
    }


def test_coverage_needs_every_falsifier_clean_on_every_space():
    p = Portfolio([Member("uniform"), Member("cma")], spaces=2)
    p.record([(0, False)], 0)
    p.record([(1, False)], 1)  # what a lockstep turn would give: each on one space
    assert not p.covered
    p.record([(0, False)], 1)
    p.record([(1, False)], 0)
    assert p.covered
    p.record([(1, True)], 1)
    assert p.clean == set()


def test_the_bandit_sweep_sends_a_round_to_a_member_not_clean_on_its_space():
    p = bandit(0, certify_rounds=4, spaces=2)
    for index, space in ((0, 0), (1, 1), (2, 0)):
        p.record([(index, False)], space)
    # 3 clean rounds + 3 missing pairs >= 4: round 3 attacks space 1, where 0 is missing
    assert p.space(3) == 1
    assert p.choose(3, clean_rounds=3) == [0]
    p.record([(0, False)], 1)
    assert p.space(4) == 0
    assert p.choose(4, clean_rounds=4) == [1]


def test_a_state_saved_with_names_only_restores_them_on_one_space_and_drops_them_on_two():
    old = {"methods": ["uniform", "cma"], "schedule": "all", "pulls": [2, 2], "wins": [0, 0]}
    one = Portfolio([Member("uniform"), Member("cma")], "all")
    one.load_state_dict({**old, "clean": ["cma"]})
    assert one.clean == {(1, 0)}
    two = Portfolio([Member("uniform"), Member("cma")], "all", spaces=2)
    two.load_state_dict({**old, "clean": ["cma"]})
    assert two.clean == set()
    two.record([(0, False), (1, False)], 1)
    again = Portfolio([Member("uniform"), Member("cma")], "all", spaces=2)
    again.load_state_dict(json.loads(json.dumps(two.state_dict())))
    assert again.clean == two.clean == {(0, 1), (1, 1)}


def test_the_state_over_spaces_is_rebuilt_from_the_log_rows():
    live = bandit(4, certify_rounds=6, spaces=2)
    rows = []
    for r in range(10):
        (index,) = live.choose(r, clean_rounds=0)
        found = outcome(index, r) and r < 6  # then a clean streak of 4 rounds
        live.record([(index, found)], live.space(r))
        rows.append(
            {
                "round": str(r + 1),
                "method": live.names[index],
                "verified": str(int(found)),
                "space": str(live.space(r)),
            }
        )
    rebuilt = bandit(4, certify_rounds=6, spaces=2)
    rebuilt.replay(rows)
    assert rebuilt.state_dict() == live.state_dict()
    assert {space for _, space in rebuilt.clean} == {0, 1}  # the streak's pairs, both spaces


def outcome(index: int, round_index: int) -> bool:
    """A fixed world: member 1 finds a counterexample 3 rounds in 4, the others never."""
    return index == 1 and round_index % 4 != 0


def play(portfolio: Portfolio, rounds: range) -> list[int]:
    """The bandit's choices over ``rounds`` of :func:`outcome`."""
    chosen = []
    for r in rounds:
        (index,) = portfolio.choose(r)
        portfolio.record([(index, outcome(index, r))])
        chosen.append(index)
    return chosen


def bandit(seed: int = 0, **kwargs) -> Portfolio:
    falsifiers = [Member("uniform"), Member("cross-entropy"), Member("cma")]
    return Portfolio(falsifiers, "bandit", seed=seed, **kwargs)


def test_the_bandit_is_deterministic_given_its_seed():
    assert play(bandit(0), range(30)) == play(bandit(0), range(30))
    assert any(play(bandit(s), range(30)) != play(bandit(0), range(30)) for s in range(1, 4))


def test_the_bandit_sends_most_rounds_to_the_falsifier_that_finds():
    chosen = play(bandit(0), range(40))
    assert chosen.count(1) > 30
    assert {0, 2} & set(chosen[:10])  # it tried the others first


def test_the_bandit_state_round_trips_and_the_run_continues_as_if_uninterrupted():
    whole = play(bandit(5), range(20))
    first = bandit(5)
    head = play(first, range(8))
    saved = json.loads(json.dumps(first.state_dict()))  # plain JSON data
    again = bandit(5)
    again.load_state_dict(saved)
    assert head + play(again, range(8, 20)) == whole


def test_the_state_is_rebuilt_from_the_falsification_log_rows():
    live = bandit(2)
    rows = []
    for r in range(12):
        (index,) = live.choose(r)
        found = outcome(index, r)
        live.record([(index, found)])
        rows.append({"round": str(r + 1), "method": live.names[index], "verified": str(int(found))})
    rebuilt = bandit(2)
    rebuilt.replay(rows)
    assert rebuilt.state_dict() == live.state_dict()


def test_a_saved_state_of_another_portfolio_is_refused():
    state = bandit().state_dict()
    with pytest.raises(ConfigError, match="saved portfolio state is for bandit"):
        Portfolio([Member("uniform")], "bandit").load_state_dict(state)


def test_coverage_needs_every_member_clean_within_the_streak():
    p = Portfolio([Member("uniform"), Member("cma")], "all")
    p.record([(0, False), (1, True)])
    assert not p.covered
    p.record([(0, False), (1, False)])
    assert p.covered
    p.record([(0, True), (1, False)])  # one finds: the streak ends for both
    assert p.clean == set()  # that round was not clean for either


def test_the_bandit_sweeps_the_members_not_yet_clean_when_the_certificate_is_in_sight():
    p = bandit(0, certify_rounds=3)
    p.record([(1, False)])  # clean streak 1, member 1 clean
    # 1 clean round + 2 missing members = 3: the next rounds go to members 0 then 2
    assert p.choose(1, clean_rounds=1) == [0]
    p.record([(0, False)])
    assert p.choose(2, clean_rounds=2) == [2]
    p.record([(2, False)])
    assert p.covered


# -- config -----------------------------------------------------------------------------
def frarl_config(**falsification):
    return config_from_dict({"method": "frarl", "falsification": falsification})


BAD_METHODS = [
    ({"methods": ["cross-entrpy"]}, r"methods\[0\]: unknown falsifier 'cross-entrpy'; did you"),
    ({"methods": []}, "falsification.methods is an empty list"),
    ({"methods": ["cma"], "method": "uniform"}, "falsification.method .* both given"),
    ({"methods": ["cma"], "options": {"samples": 3}}, "options applies to falsification.method"),
    (
        {"methods": [{"name": "uniform", "options": {"popsize": 3}}]},
        r"methods\[0\]\.options: falsifier 'uniform' has no option 'popsize'",
    ),
    ({"methods": ["cma"], "schedule": "bandt"}, "did you mean 'bandit'"),
    (
        {"methods": [{"name": "uniform", "options": {"samples": b"x"}}]},
        r"methods\[0\]\.options\.samples must be plain data",
    ),
]


@pytest.mark.parametrize(("falsification", "message"), BAD_METHODS)
def test_a_bad_methods_config_is_refused_at_load(falsification, message):
    with pytest.raises(ConfigError, match=message):
        frarl_config(**falsification)


def test_a_yaml_config_is_refused_at_the_line_of_methods(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("method: frarl\nfalsification:\n  budget: 20\n  methods: [cross-entrpy]\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:4: falsification\.methods\[0\]: unknown"):
        load_config(path)
    path.write_text("method: frarl\nfalsification:\n  method: cross-entropy\n  methods: [cma]\n")
    with pytest.raises(ConfigError, match="both given"):
        load_config(path)


def test_methods_reach_the_callback_and_the_resolved_config_loads_again(tmp_path):
    cfg = frarl_config(
        methods=["uniform", {"name": "cross-entropy", "options": {"samples": 20}}],
        schedule="bandit",
    )
    options = callback_options(cfg, None)
    assert options["method"] == ["uniform", {"name": "cross-entropy", "options": {"samples": 20}}]
    assert options["schedule"] == "bandit"
    assert cfg.falsification.method == "uniform"  # what frarl falsify runs by default
    save_config(cfg, tmp_path / "config.yaml")  # a run's config.yaml states method and methods
    assert load_config(tmp_path / "config.yaml").falsification == cfg.falsification


def test_one_method_is_unchanged():
    cfg = frarl_config(method="uniform", options={"samples": 7})
    options = callback_options(cfg, None)
    assert (options["method"], options["options"]) == ("uniform", {"samples": 7})


def test_the_clean_streak_counts_rounds_not_rows(tmp_path):
    log = tmp_path / "log.csv"
    for number, method, verified in [(1, "a", 0), (1, "b", 2), (2, "a", 0), (2, "b", 0)]:
        append_row(log, {"step": number, "round": number, "method": method, "verified": verified})
    assert clean_streak(log) == 1


def test_frarl_falsify_gives_each_falsifier_the_options_its_entry_gives():
    # frarl falsify on a portfolio run ran the first falsifier with its defaults: the
    # entry's options were dropped (they are the options of that entry, not of `options`)
    from frarl.training.config import config_from_dict

    portfolio = config_from_dict(
        {"falsification": {"methods": ["uniform", {"name": "cma", "options": {"sigma0": 0.2}}]}}
    ).falsification
    assert portfolio.method == "uniform"
    assert portfolio.options_of("uniform") is None
    assert portfolio.options_of("cma") == {"sigma0": 0.2}
    assert portfolio.options_of("cross-entropy") is None
    one = config_from_dict(
        {"falsification": {"method": "cross-entropy", "options": {"elite_fraction": 0.2}}}
    ).falsification
    assert one.options_of("cross-entropy") == {"elite_fraction": 0.2}
    assert one.options_of("cma") is None
