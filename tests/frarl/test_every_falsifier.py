"""studies.every_falsifier: each (run, falsifier, space) cell is one resumable frarl falsify."""

from __future__ import annotations

import json
import shutil

import pytest

from mtlfalsify.resources import REPOSITORY_ROOT
from studies import every_falsifier

RUN = REPOSITORY_ROOT / "results/frarl_plus_hold/runs/acc_frarl_plus_from_ppo_certified/seed_1"


@pytest.fixture
def run(tmp_path):
    """A copy of a committed ACC run (the policy, its config and status only)."""
    copy = tmp_path / "acc" / "seed_1"
    copy.mkdir(parents=True)
    for name in ("config.yaml", "model.zip", "status.json"):
        shutil.copy(RUN / name, copy / name)
    return copy


def test_every_cell_is_attacked_once_and_tabulated(run, tmp_path, capsys):
    argv = ["--runs", str(run), "--methods", "uniform", "cross-entropy", "--spaces", "rich",
            "--falsify-runs", "1", "--budget", "8", "--out", str(tmp_path / "out")]  # fmt: skip
    assert every_falsifier.main(argv) == 0
    for method in ("uniform", "cross-entropy"):
        summary = json.loads((run / "attack" / f"{method}_rich" / "summary.json").read_text())
        assert (summary["method"], summary["space"], summary["budget"]) == (method, "rich", 8)
    cells = (tmp_path / "out" / "cells.csv").read_text().splitlines()
    assert len(cells) == 3  # header + two cells
    table = (tmp_path / "out" / "tables.md").read_text()
    assert "| uniform | rich | " in table
    assert "| cross-entropy | rich | " in table
    assert "rerun: python -m studies.every_falsifier" in capsys.readouterr().out
    # a second call attacks nothing: the summaries stay as they are
    before = (run / "attack" / "uniform_rich" / "summary.json").stat().st_mtime_ns
    assert every_falsifier.main(argv) == 0
    assert (run / "attack" / "uniform_rich" / "summary.json").stat().st_mtime_ns == before


def test_a_cell_written_with_other_settings_is_refused(run, tmp_path):
    common = ["--runs", str(run), "--methods", "uniform", "--spaces", "rich",
              "--falsify-runs", "1", "--out", str(tmp_path / "out")]  # fmt: skip
    assert every_falsifier.main([*common, "--budget", "8"]) == 0
    with pytest.raises(SystemExit) as exit_info:
        every_falsifier.main([*common, "--budget", "9"])
    assert exit_info.value.code == 2
