"""Issue 26 item 3: the domain study driver (studies/domains.py) end to end, at a tiny size.

Both built-in domains with a few hundred steps, one seed and a tiny falsifier budget: every
cell's files, the summary, the resume (a second call trains and measures nothing), a cell
with a model but no measurement (measured only), FRARL's steps to the certificate (on a spec
nothing violates: the certificate's rule fires at a known round and training goes on), and
the statistics on hand-made numbers (exact one-sided Mann-Whitney p computed by hand).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from studies import domains

TINY = {
    "n_envs": 2,
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},  # iterations of 128 steps
    "frarl": {"every_iterations": 1, "n_scenarios": 2, "budget": 20, "max_runs": 1},
}
TINY_PENDULUM = dataclasses.replace(domains.builtin_domains()["pendulum"], **TINY)
TINY_LANE_KEEPING = dataclasses.replace(domains.builtin_domains()["lane_keeping"], **TINY)
ROOT = Path(__file__).resolve().parents[2]
FILES = ("model.zip", "train.json", "curve.json", "eval.json")


def study(out: Path, domain: str, *extra: str, steps: int = 384) -> list[str]:
    """``python -m studies.domains run`` on a tiny domain of this module."""
    return [
        "run", "--domain", f"tests.frarl.test_domain_study:{domain}", "--seeds", "0",
        "--steps", str(steps), "--test", "6", "--falsify-runs", "1", "--falsify-budget", "12",
        "--curve-every", "128", "--curve-n", "3", "--out", str(out), *extra,
    ]  # fmt: skip


@pytest.mark.parametrize("domain", ["TINY_PENDULUM", "TINY_LANE_KEEPING"])
def test_the_study_writes_every_file_and_a_second_call_does_nothing_new(tmp_path, capsys, domain):
    args = study(tmp_path, domain, "--methods", "ppo", "rarl", "frarl")
    assert domains.main(args) == 0
    name = globals()[domain].name
    root = tmp_path / name
    for method in ("ppo", "rarl", "frarl"):
        cell = root / method / "seed_0"
        assert all((cell / f).is_file() for f in FILES), method
        curve = json.loads((cell / "curve.json").read_text())
        assert curve[0]["step"] == 0
        assert (
            curve[-1]["step"] == json.loads((cell / "train.json").read_text())["protagonist_steps"]
        )
        measured = json.loads((cell / "eval.json").read_text())
        assert 0.0 <= measured["violation_rate"] <= 1.0
        assert set(measured["by_falsifier"]) == set(domains.PORTFOLIO)
        assert set(measured["no_corners"]["by_falsifier"]) == set(domains.PORTFOLIO)
    log = (root / "frarl" / "seed_0" / "falsification_log.csv").read_text().splitlines()
    # round-robin: each falsifier attacks every one of the domain's spaces before the next
    spaces = globals()[domain].adversary_spaces
    per_member = len(spaces()) if spaces else 1
    expected = ["cross-entropy"] * per_member + ["cma"] * per_member
    methods = [row.split(",")[2] for row in log[1:]][: len(expected)]
    assert len(methods) >= 2
    assert methods == expected[: len(methods)]
    assert json.loads((root / "rarl" / "seed_0" / "train.json").read_text())["adversary_steps"] > 0
    for f in ("summary.json", "tables.md", "curves.png"):
        assert (root / f).is_file()
    assert "| frarl | 0 |" in (root / "tables.md").read_text()
    capsys.readouterr()
    stamps = {p: p.stat().st_mtime_ns for p in root.glob("*/seed_0/*") if p.name in FILES}
    assert domains.main(args) == 0
    err = capsys.readouterr().err
    assert "training" not in err
    assert "measuring" not in err
    assert stamps == {p: p.stat().st_mtime_ns for p in stamps}


def test_a_trained_cell_without_its_measurement_is_measured_only(tmp_path, capsys):
    args = study(tmp_path, "TINY_PENDULUM", "--methods", "ppo", steps=256)
    assert domains.main(args) == 0
    cell = tmp_path / "pendulum" / "ppo" / "seed_0"
    model = (cell / "model.zip").stat().st_mtime_ns
    (cell / "eval.json").unlink()
    capsys.readouterr()
    assert domains.main(args) == 0
    err = capsys.readouterr().err
    assert "training" not in err
    assert "measuring" in err
    assert (cell / "model.zip").stat().st_mtime_ns == model
    assert (cell / "eval.json").is_file()


def test_python_dash_m_takes_a_users_module_name_domain(tmp_path):
    """``python -m studies.domains --domain module:NAME``: the user's Domain is built of
    ``studies.domains.Domain``, which under ``-m`` is not ``__main__.Domain``; it is accepted."""
    assert domains.main(study(tmp_path, "TINY_PENDULUM", "--methods", "ppo", steps=256)) == 0
    (tmp_path / "pendulum" / "tables.md").unlink()
    done = subprocess.run(
        [sys.executable, "-m", "studies.domains", "summarise", "--domain",
         "tests.frarl.test_domain_study:TINY_PENDULUM", "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "| ppo | 1 |" in (tmp_path / "pendulum" / "tables.md").read_text()


def test_other_settings_on_an_existing_cell_are_refused_with_exit_2(tmp_path, capsys):
    assert domains.main(study(tmp_path, "TINY_PENDULUM", "--methods", "ppo", steps=256)) == 0
    capsys.readouterr()
    assert domains.main(study(tmp_path, "TINY_PENDULUM", "--methods", "ppo", steps=512)) == 2
    assert "steps: 256 there, 512 asked" in capsys.readouterr().err


# the same domain (and cell folders), its FRARL adversary attacking the measured space alone
TINY_PENDULUM_ONE_SPACE = dataclasses.replace(TINY_PENDULUM, adversary_spaces=None)


def test_a_cell_trained_against_another_adversary_is_refused_and_an_old_record_accepted(
    tmp_path, capsys
):
    args = study(tmp_path, "TINY_PENDULUM", "--methods", "frarl", steps=256)
    assert domains.main(args) == 0
    cell = tmp_path / "pendulum" / "frarl" / "seed_0"
    recorded = json.loads((cell / "train.json").read_text())["settings"]
    assert recorded["env_id"] == "frarl/Pendulum-v0"
    assert recorded["adversary_falsifiers"] == list(domains.PORTFOLIO)
    assert len(recorded["adversary_spaces"]) == len(TINY_PENDULUM.adversary_spaces())
    one_space = study(tmp_path, "TINY_PENDULUM_ONE_SPACE", "--methods", "frarl", steps=256)
    assert domains.main(one_space) == 2
    assert "adversary_spaces: [{" in capsys.readouterr().err
    # a cell recorded before the adversary was: accepted, nothing retrained
    for name in ("train.json", "eval.json"):
        record = json.loads((cell / name).read_text())
        for key in ("env_id", "adversary_spaces", "adversary_falsifiers"):
            del record["settings"][key]
        (cell / name).write_text(json.dumps(record))
    capsys.readouterr()
    assert domains.main(one_space) == 0
    assert "training" not in capsys.readouterr().err


def test_an_unknown_domain_is_exit_2_naming_the_built_in_ones(capsys):
    assert domains.main(["summarise", "--domain", "pendulm"]) == 2
    said = "unknown domain 'pendulm' (built in: pendulum, smooth_pendulum, lane_keeping"
    assert said in capsys.readouterr().err


def test_steps_to_certificate_is_where_the_callbacks_certificate_first_fired(tmp_path):
    """A spec nothing violates: every round is clean; round-robin over 3 falsifiers on one
    space with certify_rounds=1 certifies at the 3rd round (every member clean in the streak).

    768 steps in iterations of 128, warm-up 192: rounds at 256, 384, 512, 640; the 3rd at 512.
    Training goes on to 768 (equal steps for every method).
    """
    spec = tmp_path / "never.mtl"
    spec.write_text("spec never = G (abs(theta) < 1000)\n", encoding="utf-8")
    domain = dataclasses.replace(TINY_PENDULUM, spec=spec, spec_name="never", adversary_spaces=None)
    cell = tmp_path / "cell"
    cell.mkdir()
    settings = {"steps": 768, "curve_every": 10_000, "curve_n": 2, "certify_rounds": 1}
    record = domains.train_cell(domain, "frarl", 0, cell, settings)
    assert record["rounds"] == 4
    assert record["steps_to_certificate"] == 512
    assert record["protagonist_steps"] == 768


def cell(method: str, seed: int, success: float, violations: float, ret: float) -> dict:
    """A hand-made per-seed row."""
    return {
        "method": method, "seed": seed, "falsifier_success": success,
        "violation_rate": violations, "mean_return": ret,
    }  # fmt: skip


def test_statistics_on_hand_made_numbers():
    rows = [
        cell("frarl", 0, 0.0, 0.0, 3.0),
        cell("frarl", 1, 0.0, 0.0, 4.0),
        cell("frarl", 2, 1 / 3, 0.0, 2.5),
        cell("ppo", 0, 2 / 3, 0.0, 1.0),
        cell("ppo", 1, 1.0, 0.0, 2.0),
        cell("ppo", 2, 1.0, 0.0, 9.0),
    ]
    result = domains.statistics(rows)
    p = {(t["better"], t["worse"], t["quantity"]): t["p"] for t in result["tests"]}
    # success: FRARL's three values are the three smallest, the one labelling of C(6, 3) = 20
    # with U = 0: p = 1/20
    assert p["frarl", "ppo", "falsifier_success"] == pytest.approx(1 / 20)
    # violations all tied: every relabelling has the observed U, p = 1
    assert p["frarl", "ppo", "violation_rate"] == pytest.approx(1.0)
    # return (greater is better): FRARL's 2.5, 3, 4 lie below PPO's 9 only, U = 3 pairs;
    # P(U <= 3) = 3-subsets of ranks 1..6 with rank sum <= 9 ({123} {124} {125} {134} {126}
    # {135} {234}) over C(6, 3): 7/20
    assert p["frarl", "ppo", "mean_return"] == pytest.approx(7 / 20)
    assert result["means"]["frarl"]["falsifier_success"] == pytest.approx(1 / 9)
    assert result["targets"] == {
        "falsifier_success <= 20% of PPO's": True,  # 1/9 <= 0.2 * 8/9
        "test violations <= PPO's": True,
        "mean return >= 95% of PPO's": False,  # 9.5/3 < 0.95 * 12/3
    }


def test_the_exact_p_is_scipys_exact_p_without_ties_and_one_sixth_on_two_by_two():
    assert domains.exact_mwu_p(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == pytest.approx(1 / 6)
    x, y = np.array([0.1, 0.5, 0.2, 0.9]), np.array([0.4, 1.2, 0.8, 1.5, 0.3])
    exact = stats.mannwhitneyu(x, y, alternative="less", method="exact").pvalue
    assert domains.exact_mwu_p(x, y) == pytest.approx(exact, rel=1e-12)
