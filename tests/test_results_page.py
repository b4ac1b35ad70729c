"""The results page (docs/results.md) against the committed policies of results/study/.

- A committed policy, re-evaluated deterministically on the first N test and random scenarios,
  gives exactly the collision and reverse counts (and the rewards) that studies/study.py wrote
  for that subset, and the page states those counts.
- The page's per-seed rows and aggregate cells are the committed full-set evaluations of the
  runs, so the tables cannot drift from the policies.
- The exact Mann-Whitney U p-value of the study script on hand-computed cases.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "study"
PAGE = ROOT / "docs" / "results.md"


@pytest.fixture(scope="module")
def page_data() -> dict:
    return json.loads((RESULTS / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def page_text() -> str:
    return PAGE.read_text(encoding="utf-8")


def test_committed_policy_reevaluates_to_the_recorded_subset_numbers(page_data, page_text):
    from frarl.car_following.evaluation import evaluate
    from frarl.car_following.training.data import scenario_set
    from frarl.training.post import load_run_policy

    check = page_data["subset_check"]
    n = check["n"]
    cfg, model = load_run_policy(RESULTS / "runs" / check["run"])
    for name in ("test", "random"):
        scenarios = scenario_set(cfg.env, name)[:n]
        m = evaluate(model, scenarios, system=cfg.system, specs=False)
        recorded = check[name]
        assert m.n_episodes == n
        assert round(m.collision_rate * n) == recorded["collisions"]
        assert round(m.reverse_rate * n) == recorded["reverses"]
        assert m.mean_reward == pytest.approx(recorded["mean_reward"], rel=1e-9, abs=1e-12)
        assert m.mean_safe_distance_violations == pytest.approx(
            recorded["mean_safe_distance_violations"], rel=1e-9, abs=1e-12
        )
        line = (
            f"| {check['run']} | first {n} {name} | {recorded['collisions']} | "
            f"{recorded['reverses']} |"
        )
        assert line in page_text, f"page lacks the subset row: {line}"


def test_page_per_seed_rows_are_the_committed_evaluations(page_text):
    rows = pd.read_csv(RESULTS / "per_seed.csv")
    assert len(rows) > 0
    for row in rows.itertuples():
        run = RESULTS / "runs" / f"{row.system}_{row.method}" / f"seed_{row.seed}"
        m = json.loads((run / "evaluation" / f"{row.scenarios}.json").read_text(encoding="utf-8"))
        assert m["n_episodes"] == 28_037
        assert row.collision_rate == m["collision_rate"]
        assert row.reverse_rate == m["reverse_rate"]
        cells = (
            f"| {row.system}_{row.method}/seed_{row.seed} | {row.scenarios} | "
            f"{100 * m['collision_rate']:.4f}% | {100 * m['reverse_rate']:.4f}% | "
            f"{m['mean_reward']:.6f} |"
        )
        assert cells in page_text, f"page lacks the per-seed row: {cells}"


def test_page_aggregate_cells_are_mean_and_std_over_the_committed_seeds(page_text):
    from studies.tables import PAPER as paper

    rows = pd.read_csv(RESULTS / "per_seed.csv")
    for (system, method, name), g in rows.groupby(["system", "method", "scenarios"]):
        cells = {}
        for key in ("reverse_rate", "collision_rate"):
            mean, std = 100 * g[key].mean(), 100 * g[key].std(ddof=1)
            cells[key] = f"{mean:.3g}% ± {std:.2g}%" if len(g) > 1 else f"{mean:.3g}%"
        paper_reverse, paper_collision = paper[name][(system, method)]
        expected = (
            f"| {system.upper()} | {method.upper()} | {len(g)} | {cells['reverse_rate']} | "
            f"{paper_reverse:g}% | {cells['collision_rate']} | {paper_collision:g}% |"
        )
        assert expected in page_text, f"page lacks the {name} row {expected}"


def test_exact_mann_whitney_u_on_hand_computed_cases():
    from studies.tables import exact_mwu_p

    # Complete separation, 3 vs 3: only 1 of C(6, 3) = 20 labellings is as extreme.
    assert exact_mwu_p(np.array([0.0, 0.1, 0.2]), np.array([1.0, 2.0, 3.0])) == 1 / 20
    # The reverse direction: every labelling has U >= 0.
    assert exact_mwu_p(np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.1, 0.2])) == 1.0
    # All tied: U = n m / 2 for every labelling.
    assert exact_mwu_p(np.zeros(4), np.zeros(4)) == 1.0
    # Ties across the groups: x = (0, 0), y = (0, 1); U_obs = 0.5 + 0.5 + 1 + 1 = 3.
    # Labellings of (0, 0, 0, 1) with x taking the 1 give U = 1; the other 3 of 6 give 3.
    assert exact_mwu_p(np.array([0.0, 0.0]), np.array([0.0, 1.0])) == 3 / 6
    # One seed is no test.
    assert np.isnan(exact_mwu_p(np.array([0.0]), np.array([1.0, 2.0])))


def test_mann_whitney_matches_brute_force_enumeration():
    import itertools

    from studies.tables import exact_mwu_p

    def u_below(a, b):
        diff = a[:, None] - b[None, :]
        return (diff < 0).sum() + 0.5 * (diff == 0).sum()

    rng = np.random.default_rng(7)
    for _ in range(40):
        n, m = rng.integers(2, 6, size=2)
        x = rng.integers(0, 4, n).astype(float)  # small integers: many ties
        y = rng.integers(0, 4, m).astype(float)
        pooled = np.concatenate([x, y])
        observed = u_below(x, y)
        hits = []
        for idx in itertools.combinations(range(n + m), n):
            mask = np.zeros(n + m, dtype=bool)
            mask[list(idx)] = True
            hits.append(u_below(pooled[mask], pooled[~mask]) >= observed - 1e-12)
        assert exact_mwu_p(x, y) == pytest.approx(np.mean(hits), abs=1e-12)


@pytest.mark.parametrize(
    ("run", "family"),
    [
        ("ba_frarl_plus_hold_smooth/seed_0", "stop_and_go"),
        ("acc_frarl_plus_hold_smooth_phase2/seed_1", "brake_pulses"),
        ("acc_frarl_plus_from_ppo/seed_4", "stop_and_go"),  # round 4: 0.3 % before phase 2
        ("acc_frarl_plus_from_ppo_certified/seed_4", "stop_and_go"),
    ],
)
def test_committed_frarl_plus_smooth_reevaluates_to_its_heldout_cell(run, family):
    """Issue 12's page: a committed FRARL+ smooth policy, re-run on a held-out family in the
    holding-brake world, gives exactly the committed cell (a clean seed and a failing one)."""
    from frarl.car_following.envs.dynamics import CarFollowingParams
    from frarl.car_following.evaluation import evaluate
    from frarl.car_following.scenarios.heldout import heldout_families
    from frarl.training.post import load_run_policy

    folder = ROOT / "results" / "frarl_plus_hold" / "runs" / run
    system, method = folder.parent.name.split("_", 1)
    cell_file = f"{system}_{method}_{folder.name}.json"
    cells = json.loads(
        (ROOT / "results" / "frarl_plus_hold" / "heldout" / "cells" / cell_file).read_text()
    )["rows"]
    (cell,) = [c for c in cells if c["scenarios"] == family and c["standstill"] == "hold"]
    _, model = load_run_policy(folder)
    scenarios = dict(heldout_families(cell["n_episodes"], seed=0))[family]
    params = CarFollowingParams(standstill="hold")
    m = evaluate(model, scenarios, system=system, specs=False, params=params)
    assert m.failure_rate == cell["failure_rate"]
    assert m.mean_reward == pytest.approx(cell["mean_reward"], rel=1e-9, abs=1e-12)
