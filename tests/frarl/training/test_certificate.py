"""Issue 12's falsification certificate: train until the falsifier fails ``certify_rounds`` times.

A spec no trace can violate makes every round come back empty, so the certificate must fire
at the ``certify_rounds``-th round; a spec every trace violates never lets it fire. Both are
checked end to end through ``frarl train``, and the certificate's count survives a resume.
"""

from __future__ import annotations

import csv
import json

import pytest

from frarl.training.config import config_from_dict
from frarl.training.falsification import clean_streak
from frarl.training.trainer import resume, train

from .conftest import tiny_dict

UNBREAKABLE = "spec safety = G (gap > -1000000)\n"  # no trace of the car-following loop fails
BROKEN = "spec safety = G (gap > 1000000)\n"  # every trace fails at once


def certified_config(tmp_path, text: str, min_steps: int = 0, **changes):
    spec = tmp_path / "planted.mtl"
    spec.write_text(text)
    falsification = {"spec": str(spec), "certify_rounds": 2, "budget": 20, "max_runs": 1}
    falsification["certify_min_steps"] = min_steps
    data = tiny_dict("frarl", total_steps=4096, falsification=falsification, **changes)
    return config_from_dict(data)


def log_rows(run):
    """The run's falsification rounds, without their wall times."""
    with (run / "falsification_log.csv").open(newline="") as handle:
        return [
            {k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)
        ]


def test_training_stops_once_the_falsifier_fails_certify_rounds_times(tmp_path):
    cfg = certified_config(tmp_path, UNBREAKABLE)
    run = train(cfg, tmp_path / "run", progress=False)
    status = json.loads((run / "status.json").read_text())
    rows = log_rows(run)
    # warm-up 512 steps, 256 steps per iteration, a round every 2 iterations: rounds at
    # 768 and 1280; the second clean one certifies the policy and ends training there
    assert [int(r["step"]) for r in rows] == [768, 1280]
    assert all(int(r["verified"]) == 0 for r in rows)
    assert status["state"] == "finished"
    assert status["certified_step"] == 1280
    assert status["steps"] < cfg.total_steps
    assert (run / "model.zip").is_file()


def test_the_certificate_waits_for_certify_min_steps(tmp_path):
    cfg = certified_config(tmp_path, UNBREAKABLE, min_steps=2000)
    run = train(cfg, tmp_path / "run", progress=False)
    rows = log_rows(run)
    # rounds at 768, 1280, 1792 are clean but before 2000; the one at 2304 certifies
    assert [int(r["step"]) for r in rows] == [768, 1280, 1792, 2304]
    assert json.loads((run / "status.json").read_text())["certified_step"] == 2304


def test_a_broken_policy_trains_to_the_end(tmp_path):
    cfg = certified_config(tmp_path, BROKEN)
    run = train(cfg, tmp_path / "run", progress=False)
    status = json.loads((run / "status.json").read_text())
    assert status["steps"] == cfg.total_steps
    assert status["certified_step"] is None
    assert all(int(r["verified"]) > 0 for r in log_rows(run))


def test_the_count_survives_a_resume(tmp_path):
    cfg = certified_config(tmp_path, UNBREAKABLE, checkpoint={"every_steps": 1024})
    whole = train(cfg, tmp_path / "whole", progress=False)
    # killed after the first clean round (768) and its checkpoint (1024), before the second
    part = train(cfg, tmp_path / "part", progress=False, stop_at=1100)
    assert clean_streak(part / "falsification_log.csv") == 1
    resume(part, progress=False)
    assert log_rows(part) == log_rows(whole)
    done = json.loads((part / "status.json").read_text())
    assert (
        done["certified_step"] == json.loads((whole / "status.json").read_text())["certified_step"]
    )


def test_clean_streak_counts_only_the_trailing_clean_rounds(tmp_path):
    path = tmp_path / "log.csv"
    assert clean_streak(path) == 0
    path.write_text("step,verified\n1,3\n2,0\n3,2\n4,0\n5,0\n")
    assert clean_streak(path) == 2


def test_a_negative_certify_rounds_is_refused():
    from frarl.callback import FrarlCallback
    from mtlfalsify.errors import ConfigError

    with pytest.raises(ConfigError, match="certify_rounds"):
        FrarlCallback(UNBREAKABLE.replace("spec safety = ", ""), [], certify_rounds=-1)
    with pytest.raises(ConfigError, match="certify_min_steps"):
        FrarlCallback(UNBREAKABLE.replace("spec safety = ", ""), [], certify_min_steps=-1)
