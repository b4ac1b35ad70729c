"""Issue 10, "Docs that say what the code does not": the README and docs/frarl.md calls work."""

from __future__ import annotations

import inspect
import json
import re
import sys

import numpy as np
import pytest

import frarl
from frarl.car_following.envs.closed_loop import ClosedLoopSystem, default_search_space
from mtlfalsify.resources import REPOSITORY_ROOT


def test_readme_evaluate_call_names_the_system():
    readme = (REPOSITORY_ROOT / "README.md").read_text()
    (call,) = re.findall(r"`frarl\.evaluate\(([^`]*)\)`", readme)
    required = [
        p.name
        for p in inspect.signature(frarl.evaluate).parameters.values()
        if p.default is inspect.Parameter.empty
    ]
    for name in required:
        assert name in call, f"README's frarl.evaluate({call}) misses the required {name}"


def test_default_search_space_takes_the_name_or_the_system():
    system = ClosedLoopSystem("acc", lambda obs: np.zeros((len(obs), 1), np.float32))
    by_name, by_system = default_search_space("acc"), default_search_space(system)
    assert by_name.initial == by_system.initial
    assert by_name.inputs == by_system.inputs
    assert np.array_equal(by_name.times, by_system.times)


def test_every_benchmark_prints_the_command_that_reruns_it():
    """A benchmark prints its rerun line, or hands its JSON to ``write_results``, which does."""
    missing = []
    for path in sorted((REPOSITORY_ROOT / "benchmarks").glob("*.py")):
        text = path.read_text()
        if "def main(" not in text:
            continue  # a helper module, not a benchmark
        prints = re.search(r"print\(f?[\"'](rerun|\$ )", text)
        if not prints and "write_results(" not in text:
            missing.append(path.name)
    assert not missing, f"these benchmarks print no rerun command: {missing}"


def test_write_results_prints_the_rerun_line_and_refuses_nan(tmp_path, capsys):
    sys.path.insert(0, str(REPOSITORY_ROOT / "benchmarks"))
    try:
        from results_file import write_results
    finally:
        sys.path.remove(str(REPOSITORY_ROOT / "benchmarks"))
    path = tmp_path / "deep" / "out.json"
    write_results(path, {"rows": [1.5]}, "python benchmarks/x.py --out out.json")
    assert json.loads(path.read_text()) == {"rows": [1.5]}
    assert "rerun: python benchmarks/x.py --out out.json" in capsys.readouterr().out
    with pytest.raises(ValueError, match="JSON compliant"):
        write_results(path, {"rows": [float("nan")]}, "x")
    assert json.loads(path.read_text()) == {"rows": [1.5]}  # the earlier file is kept


def test_demo_round_numbers_are_the_committed_logs():
    import pandas as pd

    log = pd.read_csv(REPOSITORY_ROOT / "results" / "demo" / "ba_frarl_falsification_log.csv")
    text = " ".join((REPOSITORY_ROOT / "docs" / "training.md").read_text().split())
    rho = log["min_robustness"].tolist()
    assert len(rho) == 8
    assert f"was {rho[0]:.3f} in round 1" in text
    assert f"{rho[-1]:.3f} in round 8" in text
    assert f"{log['wall_time_s'].min():.1f}-{log['wall_time_s'].max():.1f} s each" in text
    first, last = log[log["round"] <= 4], log[log["round"] > 4]
    assert (first["simulations"] == 50).all()
    assert f"{last['runs'].min()}-{last['runs'].max()} runs" in text
    assert f"({last['simulations'].min()}-{last['simulations'].max()} simulations)" in text
