import json

import pandas as pd
import pytest

from frarl.car_following.report import rate_table
from frarl.reporting import aggregate, find_runs, write_report
from frarl.training.config import config_from_dict, save_config
from frarl.training.run_folder import RunFolder, write_json
from mtlfalsify.errors import ConfigError


def make_run(root, method, system, seed, collision, reverse, reward=-0.1, curve_shift=0.0):
    run = RunFolder(root)
    root.mkdir(parents=True)
    save_config(config_from_dict({"method": method, "system": system, "seed": seed}), run.config)
    for scenarios in ("test", "random"):
        write_json(
            run.evaluation(scenarios),
            {
                "n_episodes": 100,
                "collision_rate": collision,
                "reverse_rate": reverse,
                "mean_reward": reward,
                "mean_safe_distance_violations": 3.0,
                "min_robustness": -1.0,
                "violated_rate": collision + reverse,
                "robustness": {"safety": {"min": -1.0}},
            },
        )
    rows = [
        {
            "step": s,
            "scenarios": sc,
            "mean_reward": -1 + s / 1000 + curve_shift,
            "mean_safe_distance_violations": 10 - s / 100,
        }
        for s in (0, 500, 1000)
        for sc in ("test", "random")
    ]
    pd.DataFrame(rows).to_csv(run.curves_csv, index=False)
    return run


@pytest.fixture
def runs(tmp_path):
    make_run(tmp_path / "ppo0", "ppo", "ba", 0, 0.04, 0.002)
    make_run(tmp_path / "ppo1", "ppo", "ba", 1, 0.06, 0.004, curve_shift=0.2)
    make_run(tmp_path / "frarl0", "frarl", "ba", 0, 0.0, 0.0)
    return tmp_path


def test_aggregate_mean_and_sample_std_over_seeds(runs):
    agg = aggregate(find_runs([runs]), "test")
    row = agg.loc[("ba", "ppo")]
    assert row["n_seeds"] == 2
    assert row["collision_rate_mean"] == pytest.approx(0.05)
    # sample std of (0.04, 0.06) is 0.01 * sqrt(2)
    assert row["collision_rate_std"] == pytest.approx(0.01414213562, rel=1e-6)
    assert agg.loc[("ba", "frarl")]["collision_rate_std"] == 0.0


def test_rate_table_is_shaped_like_table_two(runs):
    table = rate_table(find_runs([runs]), "test")
    lines = table.strip().splitlines()
    assert lines[0] == "| Violation | BA Reverse | BA Collision |"
    assert lines[2].startswith("| PPO | 0.3% ± 0.14% | 5% ± 1.4% |")
    assert lines[3] == "| FRARL | 0% | 0% |"  # one seed: no std
    assert len(lines) == 4  # no RARL row without RARL runs


def test_report_renders_tables_and_pngs(runs, tmp_path):
    (runs / "ppo0" / "falsification").mkdir()
    (runs / "ppo0" / "falsification" / "summary.json").write_text(
        json.dumps({"n_runs": 5, "n_falsified": 4, "min_robustness": -2.5, "simulations": 900})
    )
    out = tmp_path / "report"
    report = write_report([runs], out)
    text = report.read_text()
    assert "Table II" in text
    assert "Table III" in text
    assert "| BA | PPO | 0 | 4/5 | -2.5 | 900 |" in text
    for scenarios in ("test", "random"):
        png = out / f"curves_ba_{scenarios}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"curves_ba_{scenarios}.png" in text


def test_report_without_runs_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="no run folders"):
        find_runs([tmp_path])
