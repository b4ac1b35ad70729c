"""Committed policies on held-out scenario families, both standstill models, shield or not.

Issue 12's measurement side, no training: every final policy under ``results/study/runs/``
(or ``--runs``) is evaluated deterministically on the held-out families of
:mod:`frarl.car_following.scenarios.heldout` (never drawn in training or falsification) and, with
``--full-sets``, on the full test and random sets, under the paper's point mass
(``standstill: reverse``) and with holding brakes (``hold``), each plain and behind the
safety shield of :mod:`frarl.car_following.shield` (a baseline, reported apart from FRARL's own
numbers)::

    python -m studies.heldout [--n 1000] [--full-sets] [--out results/heldout]

Each (run, set, standstill, shield) cell is one row of ``per_run.csv``; ``summary.csv`` has the
mean and worst (max) over seeds and ``tables.md`` the page's tables. Cells are cached one JSON
file per run under ``OUT/cells/`` (atomic writes), so an interrupted run resumes where it
stopped. Rerun command printed at the end.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import pandas as pd

from frarl.car_following.envs.dynamics import STANDSTILL_MODES, CarFollowingParams
from frarl.car_following.evaluation import evaluate
from frarl.car_following.scenarios.heldout import heldout_families
from frarl.car_following.shield import shielded
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.training.post import load_run_policy
from mtlfalsify.atomic import atomic_write_text
from studies.tables import run_folders, run_key

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "results" / "study" / "runs"
OUT = ROOT / "results" / "heldout"
QUANTITIES = ("collision_rate", "reverse_rate", "failure_rate", "mean_reward", "safe_violations")


def evaluate_cells(
    run: Path, n: int, full_sets: bool, shields: tuple[bool, ...] = (False, True)
) -> list[dict]:
    """Every (set, standstill, shield) cell of one run's final policy (``shields``: which)."""
    cfg, model = load_run_policy(run)
    system, method, seed = run_key(run)
    sets = dict(heldout_families(n, seed=0))
    if full_sets:
        for name in ("test", "random"):
            sets[name] = fixed_subset(scenario_set(cfg.env, name), None, cfg.evaluation.seed)
    rows = []
    for (name, scenarios), standstill, shield in itertools.product(
        sets.items(), STANDSTILL_MODES, shields
    ):
        params = CarFollowingParams(standstill=standstill)
        policy = shielded(model, params=params) if shield else model
        m = evaluate(policy, scenarios, system=system, specs=False, params=params)
        rows.append(
            {
                "system": system,
                "method": method,
                "seed": seed,
                "scenarios": name,
                "standstill": standstill,
                "shield": shield,
                "n_episodes": m.n_episodes,
                "collision_rate": m.collision_rate,
                "reverse_rate": m.reverse_rate,
                "failure_rate": m.failure_rate,
                "mean_reward": m.mean_reward,
                "safe_violations": m.mean_safe_distance_violations,
            }
        )
    return rows


def summarize(per_run: pd.DataFrame) -> pd.DataFrame:
    """Mean and worst (max; min for reward) over seeds per cell."""
    keys = ["system", "method", "scenarios", "standstill", "shield"]
    grouped = per_run.groupby(keys, sort=False)
    out = grouped[list(QUANTITIES)].mean().add_suffix("_mean")
    worst = grouped[["collision_rate", "reverse_rate", "failure_rate"]].max().add_suffix("_worst")
    out = out.join(worst)
    out.insert(0, "n_seeds", grouped.size())
    return out.reset_index()


def markdown(summary: pd.DataFrame) -> str:
    """One table per system: failure rate mean (worst seed) per set, method, model, shield."""
    lines = []
    for system, by_system in summary.groupby("system", sort=False):
        sets = list(dict.fromkeys(by_system["scenarios"]))
        lines += [
            f"### {system.upper()}: failure rate (collision + reverse), mean over seeds "
            "(worst seed)",
            "",
            "| method | standstill | shield | " + " | ".join(sets) + " |",
            "|---|---|---|" + "---|" * len(sets),
        ]
        keys = ["method", "standstill", "shield"]
        for (method, standstill, shield), rows in by_system.groupby(keys, sort=False):
            cells = []
            for name in sets:
                row = rows[rows["scenarios"] == name].iloc[0]
                mean, worst = 100 * row["failure_rate_mean"], 100 * row["failure_rate_worst"]
                cells.append(f"{mean:.2f}% ({worst:.2f}%)")
            label = "shield (baseline)" if shield else "-"
            lines.append(f"| {method} | {standstill} | {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Evaluate every run (cached per run), then write the per-run, summary and page tables."""
    parser = argparse.ArgumentParser(prog="python -m studies.heldout", description=__doc__)
    parser.add_argument("--runs", type=Path, default=RUNS, help="folder of run folders")
    parser.add_argument("--n", type=int, default=1000, help="scenarios per held-out family")
    parser.add_argument("--full-sets", action="store_true", help="also the full test/random")
    parser.add_argument("--out", type=Path, default=OUT, help="results folder")
    parser.add_argument("--methods", default="", help="comma-separated methods (default: all)")
    parser.add_argument("--no-shield", action="store_true", help="skip the shield baseline cells")
    args = parser.parse_args(argv)
    wanted = {m for m in args.methods.split(",") if m}
    runs = [r for r in run_folders(args.runs) if not wanted or run_key(r)[1] in wanted]
    if not runs:
        parser.error(f"no run folders under {args.runs}")
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    start = time.perf_counter()
    for i, run in enumerate(runs, 1):
        cache = cells / f"{run.parent.name}_{run.name}.json"
        if cache.is_file():
            cached = json.loads(cache.read_text(encoding="utf-8"))
            same = cached["n"] == args.n and cached["full_sets"] == args.full_sets
            if same and cached.get("no_shield", False) == args.no_shield:
                rows += cached["rows"]
                continue
        shields = (False,) if args.no_shield else (False, True)
        found = evaluate_cells(run, args.n, args.full_sets, shields)
        payload = {"n": args.n, "full_sets": args.full_sets, "rows": found}
        if args.no_shield:
            payload["no_shield"] = True
        atomic_write_text(cache, json.dumps(payload, indent=1) + "\n", overwrite=True)
        rows += found
        print(f"[{i}/{len(runs)}] {run} ({time.perf_counter() - start:.0f} s)", file=sys.stderr)
    per_run = pd.DataFrame(rows)
    summary = summarize(per_run)
    atomic_write_text(args.out / "per_run.csv", per_run.to_csv(index=False), overwrite=True)
    atomic_write_text(args.out / "summary.csv", summary.to_csv(index=False), overwrite=True)
    atomic_write_text(args.out / "tables.md", markdown(summary), overwrite=True)
    print(markdown(summary))
    rerun = f"python -m studies.heldout --runs {args.runs} --n {args.n} --out {args.out}"
    rerun += f" --methods {args.methods}" if args.methods else ""
    rerun += " --no-shield" if args.no_shield else ""
    print(f"rerun: {rerun}{' --full-sets' if args.full_sets else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
