"""Issue 26.1 through ``frarl train``: ``falsification.methods``, its certificate and its resume.

Tiny car-following runs (warm-up 512 steps, 256 steps per iteration, a round every 2
iterations: rounds at 768, 1280, 1792, ...), as in ``test_certificate.py``.
"""

from __future__ import annotations

import csv
import json

from frarl.portfolio import Portfolio, members
from frarl.training.config import config_from_dict
from frarl.training.trainer import resume, train

from .conftest import tiny_dict

UNBREAKABLE = "spec safety = G (gap > -1000000)\n"  # no trace of the car-following loop fails
BROKEN = "spec safety = G (gap > 1000000)\n"  # every trace fails at once


def portfolio_config(tmp_path, text, falsification, **changes):
    spec = tmp_path / "planted.mtl"
    spec.write_text(text)
    settings = {"spec": str(spec), "budget": 20, "max_runs": 1, "n_scenarios": 2}
    falsification = {**settings, **falsification}
    return config_from_dict(
        tiny_dict("frarl", total_steps=4096, falsification=falsification, **changes)
    )


def log_rows(run):
    """The run's falsification rows, without their wall times."""
    with (run / "falsification_log.csv").open(newline="") as handle:
        return [
            {k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)
        ]


def test_a_portfolio_run_certifies_only_once_every_falsifier_came_back_clean(tmp_path):
    falsification = {"methods": ["uniform", "cross-entropy"], "certify_rounds": 1}
    cfg = portfolio_config(tmp_path, UNBREAKABLE, falsification)
    run = train(cfg, tmp_path / "run", progress=False)
    rows = log_rows(run)
    # one clean round would do for one falsifier; the portfolio needs both in turn
    assert [(int(r["step"]), r["method"]) for r in rows] == [
        (768, "uniform"),
        (1280, "cross-entropy"),
    ]
    assert json.loads((run / "status.json").read_text())["certified_step"] == 1280


def test_a_bandit_run_resumes_as_the_uninterrupted_one_chooses(tmp_path):
    falsification = {
        "methods": ["uniform", {"name": "cross-entropy", "options": {"samples": 10}}],
        "schedule": "bandit",
        "seed": 3,
    }
    cfg = portfolio_config(tmp_path, BROKEN, falsification, checkpoint={"every_steps": 1024})
    whole = train(cfg, tmp_path / "whole", progress=False)
    part = train(cfg, tmp_path / "part", progress=False, stop_at=2100)  # checkpoint at 2048
    resume(part, progress=False)
    expected = [(r["step"], r["method"], r["verified"]) for r in log_rows(whole)]
    assert [(r["step"], r["method"], r["verified"]) for r in log_rows(part)] == expected
    assert len(expected) == 7  # rounds at 768, 1280, ..., 3840
    assert all(int(verified) > 0 for _, _, verified in expected)  # every falsifier wins
    # the check has teeth: a bandit that forgot its 3 rounds before the checkpoint would
    # choose otherwise after it
    fresh = Portfolio(members(list(cfg.falsification.methods)), "bandit", seed=3)
    forgetful = []
    for r in range(3, 7):
        (index,) = fresh.choose(r)
        fresh.record([(index, True)])
        forgetful.append(fresh.names[index])
    assert [method for _, method, _ in expected[3:]] != forgetful


def test_every_falsifier_attacks_every_space_before_the_certificate(tmp_path):
    """Two falsifiers over two spaces: four (falsifier, space) pairs, each attacked once.

    Round r attacks space r % 2; a member turn of ``r % 2`` would tie uniform to the train
    space and cross-entropy to the rich one, and certify without either seeing the other.
    """
    falsification = {
        "methods": ["uniform", "cross-entropy"],
        "spaces": ["train", "rich"],
        "certify_rounds": 1,
    }
    cfg = portfolio_config(tmp_path, UNBREAKABLE, falsification)
    run = train(cfg, tmp_path / "run", progress=False)
    pairs = [(int(r["step"]), r["method"], r["space"]) for r in log_rows(run)]
    assert pairs == [
        (768, "uniform", "0"),
        (1280, "uniform", "1"),
        (1792, "cross-entropy", "0"),
        (2304, "cross-entropy", "1"),
    ]
    assert json.loads((run / "status.json").read_text())["certified_step"] == 2304
