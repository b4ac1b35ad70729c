"""Eq. (14) split by case: the parts sum to the returns, and the study CLI agrees with evaluate."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from frarl.car_following.envs.dynamics import CarFollowingParams
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.evaluation import evaluate
from frarl.car_following.evaluation.reward_terms import acc_reward_terms
from frarl.car_following.scenarios import random_scenarios
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.training.post import load_run_policy
from mtlfalsify.errors import ConfigError
from studies import reward_terms


def noise(obs):
    rng = np.random.default_rng(len(obs))
    return rng.uniform(-1.0, 1.0, (len(obs), 1)).astype(np.float32)


def coast(obs):
    return np.full((len(obs), 1), -0.05, dtype=np.float32)  # a little slower, never closer


@pytest.mark.parametrize("standstill", ["reverse", "hold"])
def test_the_terms_sum_to_the_returns(standstill):
    result = rollout(
        "acc",
        noise,
        random_scenarios(120, seed=2),
        record=True,
        params=CarFollowingParams(standstill=standstill),
    )
    terms = acc_reward_terms(result)
    failed = np.isin(result.outcome_names(), ["collision", "reverse"])
    assert failed.any()
    assert terms.failure == pytest.approx(-failed.mean(), abs=1e-12)
    assert terms.mean_reward == pytest.approx(result.returns.mean(), abs=1e-9)
    assert terms.too_close < 0.0
    assert terms.too_slow < 0.0
    assert 0.0 < terms.close_share + terms.slow_share <= 1.0


def test_a_policy_that_falls_behind_pays_only_the_slow_term():
    scenarios = random_scenarios(40, seed=4, accel_range=(0.0, 0.0))
    result = rollout("acc", coast, scenarios, record=True)
    terms = acc_reward_terms(result)
    assert (terms.failure, terms.too_close, terms.close_share) == (0.0, 0.0, 0.0)
    assert terms.slow_share > 0.9
    assert 0.0 < terms.slow_speed_ratio < 1.0
    assert terms.margin_median > 0.0
    assert terms.too_slow == pytest.approx(result.returns.mean(), abs=1e-9)


def test_an_unrecorded_rollout_is_a_config_error():
    result = rollout("acc", coast, random_scenarios(3, seed=0))
    with pytest.raises(ConfigError, match="recorded"):
        acc_reward_terms(result)


def test_the_study_agrees_with_evaluate_on_a_committed_policy(tmp_path):
    assert (
        reward_terms.main(
            ["--runs", "results/study/runs", "--labels", "ppo", "--n", "30", "--out", str(tmp_path)]
        )
        == 0
    )
    per_run = pd.read_csv(tmp_path / "per_run.csv")
    assert sorted(per_run["seed"]) == list(range(6))
    assert "| ppo | 6 |" in (tmp_path / "tables.md").read_text()
    row = per_run[per_run["seed"] == 1].iloc[0]
    cfg, model = load_run_policy("results/study/runs/acc_ppo/seed_1")
    chosen = fixed_subset(scenario_set(cfg.env, "test"), 30, cfg.evaluation.seed)
    metrics = evaluate(model, chosen, system="acc", specs=False)
    assert row["mean_reward"] == pytest.approx(metrics.mean_reward, abs=1e-9)


def test_the_study_refuses_a_folder_without_acc_runs(tmp_path):
    with pytest.raises(SystemExit) as exc:
        reward_terms.main(["--runs", str(tmp_path), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
