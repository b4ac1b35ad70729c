"""FRARL in ``frarl train``: the :class:`frarl.FrarlCallback` options a run config sets.

``frarl train`` builds the same public callback a user passes to ``PPO.learn`` (Algorithm 1,
:mod:`frarl.callback`) from the run config; :func:`callback_options` is the part every world
shares (the car-following spec and spaces: :mod:`frarl.car_following.training.falsification`).
:func:`clean_streak` reads back the certificate's count of clean rounds on resume.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from frarl.training.config import TrainConfig


def callback_options(cfg: TrainConfig, log_csv: Path | None) -> dict[str, Any]:
    """The :class:`FrarlCallback` keyword arguments a run config sets, for every kind of env.

    Algorithm 1's k (``every_iterations``), n (``n_scenarios``), t_f (``warmup_steps``) and
    mixing ratio, the falsifier (or issue 26's portfolio, ``falsification.methods`` with its
    ``schedule``) and its budget, the pool and its replay options, and the certificate
    stopping rule.
    """
    f = cfg.falsification
    return {
        "every_iterations": f.every_iterations,
        "n_scenarios": f.n_scenarios,
        "warmup_steps": cfg.warmup_steps,
        "method": f.method if f.methods is None else list(f.methods),
        "schedule": f.schedule,
        "options": f.options,
        "budget": f.budget,
        "max_runs": f.max_runs,
        "mixing_ratio": f.mixing_ratio,
        "pool_size": f.pool_size,
        "seed": f.seed,
        "log_csv": log_csv,
        "replay_worst": f.replay_worst,
        "perturbations": f.perturbations,
        "perturbation_scale": f.perturbation_scale,
        "certify_rounds": f.certify_rounds,
        "certify_min_steps": f.certify_min_steps,
    }


def clean_streak(log_csv: Path) -> int:
    """Consecutive rounds at the end of ``falsification_log.csv`` that verified nothing.

    What the certificate (``certify_rounds``) has counted so far: a resumed run reads it back
    from the log, which a resume has cut at the checkpoint's step. The rows of one round (a
    portfolio's ``schedule: all`` logs one per falsifier, ``round`` says which) count once.
    """
    if not log_csv.is_file():
        return 0
    with log_csv.open(newline="", encoding="utf-8") as handle:
        rows = [(row.get("round"), int(row["verified"])) for row in csv.DictReader(handle)]
    rounds: dict[Any, int] = {}  # a portfolio's round logs a row per falsifier
    for index, (number, count) in enumerate(rows):
        key = index if number is None else number
        rounds[key] = rounds.get(key, 0) + count
    streak = 0
    for count in reversed(list(rounds.values())):
        if count:
            break
        streak += 1
    return streak
