"""Where ACC policies lose reward: eq. (14) per case on the test (or random) set.

For every finished ACC run under ``--runs`` (``acc_<label>/seed_<k>``, e.g. the committed
``results/study/runs`` and ``results/frarl_plus_hold/runs``) the final deterministic policy is
rolled out over the set in the world it was trained in (``env.standstill``) and its mean
return is split by :func:`frarl.car_following.evaluation.reward_terms.acc_reward_terms` into
failures, steps too close and steps slower than the leader, with the share of steps in each case,
the median speed ratio on the slow steps and the median margin ``gap - s_safe``. One row per run in
``per_run.csv`` and ``tables.md`` (mean over seeds per label) under ``--out``::

    python -m studies.reward_terms --runs results/study/runs results/frarl_plus_hold/runs
        --labels ppo,frarl,frarl_plus_from_ppo --out results/frarl_plus_hold/reward_terms
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import pandas as pd

from frarl.car_following.evaluation.reward_terms import AccRewardTerms, acc_reward_terms
from studies.tables import final_policy_rollouts, run_key, select_runs, write_run_study


def run_terms(run: Path, scenarios: str, n: int | None) -> dict:
    """One run's row: the mean eq. (14) terms of its final policy on ``scenarios``."""
    ((cfg, _, size, result),) = final_policy_rollouts(run, [scenarios], n)
    terms = acc_reward_terms(result)
    _, label, seed = run_key(run)
    return {
        "label": label,
        "seed": seed,
        "standstill": cfg.env.standstill,
        "scenarios": scenarios,
        "n": size,
        **terms.to_dict(),
    }


def markdown(per_run: pd.DataFrame) -> str:
    """Mean over seeds per label, one table row each."""
    cols = ["mean_reward", *(f.name for f in dataclasses.fields(AccRewardTerms))]
    table = per_run.groupby("label", sort=False)[cols].mean()
    seeds = per_run.groupby("label", sort=False)["seed"].count()
    lines = ["| label | seeds | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for label, row in table.iterrows():
        cells = " | ".join(f"{row[c]:.4g}" for c in cols)
        lines.append(f"| {label} | {seeds[label]} | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Split every ACC run's reward, write ``per_run.csv`` and ``tables.md``."""
    parser = argparse.ArgumentParser(
        prog="python -m studies.reward_terms",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="folders of runs")
    parser.add_argument("--labels", default="", help="comma-separated labels (default: all)")
    parser.add_argument("--scenarios", default="test", choices=("test", "random"))
    parser.add_argument("--n", type=int, default=None, help="a fixed subset (default: all)")
    parser.add_argument("--out", type=Path, required=True, help="results folder")
    args = parser.parse_args(argv)
    runs = select_runs(args.runs, args.labels, {"acc"})
    if not runs:
        parser.error(f"no finished ACC run folders under {' '.join(map(str, args.runs))}")
    write_run_study(args.out, runs, lambda run: [run_terms(run, args.scenarios, args.n)], markdown)
    roots = " ".join(map(str, args.runs))
    rerun = f"python -m studies.reward_terms --runs {roots} --scenarios {args.scenarios}"
    rerun += f" --out {args.out}"
    rerun += f" --labels {args.labels}" if args.labels else ""
    print(f"rerun: {rerun}{f' --n {args.n}' if args.n else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
