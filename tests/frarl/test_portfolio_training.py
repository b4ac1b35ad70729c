"""Issue 26.1: FrarlCallback with a portfolio of falsifiers, end to end in tiny training runs.

The pendulum example runs every falsifier of the registry in one round; the toy corner env
(:mod:`tests.frarl.portfolio_toy`) plants a weakness that only a test-registered ``corner``
falsifier finds, for the certificate and the bandit.
"""

from __future__ import annotations

import csv

import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import frarl
from frarl.examples import pendulum
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify import registry

from .portfolio_toy import SAFE_SPEC, STEPS, Corner, corner_callback, corner_model

#: Every falsifier of the registry that the pendulum's (not differentiable) closed loop takes.
STEPPED = [name for name in registry.available_falsifiers() if name != "gradient"]


@pytest.fixture
def corner(monkeypatch):
    """The ``corner`` falsifier, registered for this test only."""
    monkeypatch.setitem(registry.BUILTIN_FALSIFIERS, "corner", Corner)


def pendulum_ppo() -> PPO:
    venv = make_vec_env("frarl/Pendulum-v0", 1, seed=0, wrapper_class=frarl.ScenarioWrapper)
    return PPO(
        "MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]}
    )


def test_every_falsifier_of_the_registry_runs_in_a_portfolio_round_on_the_pendulum(tmp_path):
    assert {"uniform", "montecarlo", "cross-entropy", "cma", "nevergrad"} <= set(STEPPED)
    model = pendulum_ppo()
    log = tmp_path / "log.csv"
    callback = frarl.FrarlCallback(
        pendulum.SPEC_PATH,
        pendulum.search_space(),
        method=STEPPED,
        schedule="all",
        every_iterations=1,
        n_scenarios=1,
        budget=20,
        max_runs=1,
        log_csv=log,
    )
    model.learn(128, callback=callback)  # one round, at step 64
    assert [row["method"] for row in callback.history] == STEPPED
    assert all(row["simulations"] > 0 and row["round"] == 1 for row in callback.history)
    with log.open(newline="") as handle:
        assert [row["method"] for row in csv.DictReader(handle)] == STEPPED


def test_gradient_in_a_portfolio_on_a_loop_that_is_not_differentiable_is_refused_at_step_0():
    model = pendulum_ppo()
    callback = frarl.FrarlCallback(
        pendulum.SPEC_PATH, pendulum.search_space(), method=["cross-entropy", "gradient"]
    )
    with pytest.raises(ConfigError, match=r"method\[1\] \('gradient'\).*differentiable"):
        model.learn(128, callback=callback)
    assert model.num_timesteps == 0


def test_a_typo_in_a_portfolio_is_refused_at_step_0_naming_its_entry():
    model = pendulum_ppo()
    callback = frarl.FrarlCallback(
        pendulum.SPEC_PATH, pendulum.search_space(), method=["cma", "unifrm"]
    )
    with pytest.raises(ConfigError, match=r"method\[1\] \('unifrm'\).*did you mean 'uniform'"):
        model.learn(128, callback=callback)
    assert model.num_timesteps == 0


def test_gradient_runs_in_a_portfolio_round_where_the_closed_loop_is_differentiable():
    from frarl.car_following.envs.vec_env import CarFollowingVecEnv
    from frarl.car_following.training.data import scenario_set
    from frarl.training.config import config_from_dict
    from frarl.training.ppo import make_ppo
    from mtlfalsify.falsify import InputSignal, SearchSpace
    from mtlfalsify.resources import shipped_spec

    from .training.conftest import tiny_dict

    cfg = config_from_dict(tiny_dict("frarl"))
    env = CarFollowingVecEnv(8, "ba", scenario_set(cfg.env, "train"), seed=cfg.seed)
    model = make_ppo(cfg.ppo, env, seed=cfg.seed)
    space = SearchSpace(
        initial={"gap_offset": (0.0, 40.0), "v_lead0": (10.0, 40.0)},
        inputs={"a_lead": InputSignal((-10.0, 3.0), 11, "pchip")},
        horizon=20.0,
        dt=0.04,
    )
    callback = frarl.FrarlCallback(
        shipped_spec("frarl/ba.mtl"),
        space,
        spec_name="safety",
        method=["cross-entropy", {"name": "gradient", "options": {"chains": 4}}],
        schedule="all",
        every_iterations=1,
        n_scenarios=2,
        budget=20,
        max_runs=1,
    )
    model.learn(model.n_steps * env.num_envs * 2, callback=callback)
    assert [row["method"] for row in callback.history] == ["cross-entropy", "gradient"]
    assert all(row["simulations"] > 0 for row in callback.history)


def test_the_planted_weakness_is_found_by_the_portfolio_and_by_no_other_member(corner):
    for alone in ("uniform", "cross-entropy"):
        callback = corner_callback([alone])
        corner_model().learn(4 * STEPS, callback=callback)
        assert len(callback.pool) == 0, alone  # three rounds of 20 simulations miss it
    callback = corner_callback(["uniform", "cross-entropy", "corner"])  # round-robin
    corner_model().learn(4 * STEPS, callback=callback)
    assert [row["method"] for row in callback.history] == ["uniform", "cross-entropy", "corner"]
    assert [row["verified"] for row in callback.history] == [0, 0, 2]
    assert callback.pool.arrays["a"].min() > 0.99  # the corner


def test_the_certificate_needs_every_falsifier_of_the_portfolio_clean(corner):
    # a spec nothing violates: round-robin over two falsifiers needs both rounds
    callback = corner_callback(["uniform", "cross-entropy"], spec=SAFE_SPEC, certify_rounds=1)
    corner_model().learn(10 * STEPS, callback=callback)
    assert [row["method"] for row in callback.history] == ["uniform", "cross-entropy"]
    assert callback.certified_step == 2 * STEPS
    # uniform alone comes back clean and certifies at its first round ...
    callback = corner_callback(["uniform"], certify_rounds=1)
    corner_model().learn(10 * STEPS, callback=callback)
    assert callback.certified_step == STEPS
    # ... but not with a member that finds the planted weakness, under any schedule
    for schedule in ("round-robin", "bandit", "all"):
        callback = corner_callback(["uniform", "corner"], certify_rounds=1, schedule=schedule)
        corner_model().learn(6 * STEPS, callback=callback)
        assert callback.certified_step is None, schedule
        assert callback.rounds == 5


def test_the_bandit_resumes_from_its_state_or_from_the_falsification_log(corner, tmp_path):
    methods = ["uniform", "cross-entropy", "corner"]
    whole = corner_callback(methods, schedule="bandit", seed=3)
    corner_model().learn(7 * STEPS, callback=whole)  # rounds at 32, ..., 192
    chosen = [row["method"] for row in whole.history]
    assert chosen.count("corner") >= 3  # the bandit learnt where the counterexamples are
    for how in ("state", "log"):
        log = tmp_path / f"{how}.csv"
        first = corner_callback(methods, schedule="bandit", seed=3, log_csv=log)
        model = corner_model()
        model.learn(3 * STEPS, callback=first)  # rounds at 32 and 64
        second = corner_callback(methods, schedule="bandit", seed=3, log_csv=log)
        if how == "state":
            second.load_state_dict(first.state_dict())
        else:  # what frarl train --resume restores; the portfolio replays the log
            second.rounds, second.clean_rounds = first.rounds, first.clean_rounds
            second.last_step = first.last_step
        model.learn(4 * STEPS, callback=second, reset_num_timesteps=False)
        resumed = [row["method"] for row in first.history + second.history]
        assert resumed == chosen, how
        assert second.portfolio.state_dict() == whole.portfolio.state_dict(), how


def test_each_falsifier_is_logged_and_named_in_the_verbose_line(corner, tmp_path, capsys):
    log = tmp_path / "log.csv"
    callback = corner_callback(["uniform", "corner"], schedule="all", log_csv=log, verbose=1)
    corner_model().learn(2 * STEPS, callback=callback)
    out = capsys.readouterr().out
    assert f"FRARL round 1 at step {STEPS} (uniform): 0 of 0" in out
    assert f"FRARL round 1 at step {STEPS} (corner): 2 of 2" in out
    with log.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["round"], r["method"], r["verified"]) for r in rows] == [
        ("1", "uniform", "0"),
        ("1", "corner", "2"),
    ]
