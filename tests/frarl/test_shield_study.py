"""``studies/shield.py``: the shield baseline's tables, from hand-made measurement folders."""

from __future__ import annotations

import json

import pytest
import yaml

from studies import shield as study


def write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def summary(falsified, rho, world, shield, budget=1000):
    data = {"budget": budget, "n_runs": 3, "n_falsified": falsified, "min_robustness": rho}
    data["standstill"] = world
    return {**data, "shield": True} if shield else data


def metrics(collision, reward):
    return {"collision_rate": collision, "reverse_rate": 0.0, "mean_reward": reward}


@pytest.fixture
def folders(tmp_path):
    """Seeds 0 and 1 of ba_frarl, hold world only; seed 1's plain rich run used budget 500."""
    runs, plain = tmp_path / "shield", tmp_path / "study"
    for seed in (0, 1):
        for root, shield in ((runs, True), (plain, False)):
            run = root / "ba_frarl" / f"seed_{seed}"
            run.mkdir(parents=True)
            (run / "config.yaml").write_text(yaml.safe_dump({"method": "frarl", "system": "ba"}))
            for space in study.SPACES:
                name = study.shield_folder(space, "hold")
                name = name if shield else study.PLAIN_FALSIFICATION[(space, "hold")]
                budget = 500 if (seed, space, shield) == (1, "rich", False) else 1000
                rho = 0.5 if shield else -0.1 * (seed + 1)
                found = summary(0 if shield else 3, rho, "hold", shield, budget)
                write(run / name / "summary.json", found)
            suffix = "_hold_shield" if shield else "_hold"
            for name in study.SETS:
                write(
                    run / "evaluation" / f"{name}{suffix}.json",
                    metrics(0.0 if shield else 0.01, -seed),
                )
    return runs, plain, tmp_path / "out"


def test_the_tables_sum_runs_and_average_rates_over_seeds(folders):
    runs, plain, out = folders
    assert study.main(["--runs", str(runs), "--plain", str(plain), "--out", str(out)]) == 0
    rows = study.collect(runs, plain)
    # seed 1's plain row is left out: its rich falsification is not the same measurement
    assert sorted(zip(rows["seed"], rows["policy"], strict=True)) == [
        (0, "plain"),
        (0, "shield"),
        (1, "shield"),
    ]
    table = (out / "tables.md").read_text()
    assert "| FRARL + shield (baseline) | 2 | 0/6 | 0/6 | 0.5 | 0.5 | 0.000% |" in table
    assert "| FRARL | 1 | 3/3 | 3/3 | -0.1 | -0.1 | 1.000% |" in table
    assert "-0.5000" in table  # the shielded test reward: mean of 0 and -1
    assert (out / "per_seed.csv").read_text().count("\n") == 4


def test_a_summary_of_the_wrong_world_is_an_error(folders):
    runs, plain, _ = folders
    path = runs / "ba_frarl" / "seed_0" / study.shield_folder("train", "hold") / "summary.json"
    write(path, summary(0, 0.5, "reverse", True))
    with pytest.raises(study.ConfigError, match="not the hold world's shield policy"):
        study.collect(runs, plain)
