"""Does a policy keep up? Its speed as a share of the leader's, and its gaps (issue 26 item 2).

For every finished run under ``--runs`` (``<system>_<label>/seed_<k>``; BA and ACC) the final
deterministic policy is rolled out over the test and the random set in the world it was
trained in (``env.standstill``), as ``evaluate`` rolls it out, and
:mod:`frarl.car_following.evaluation.keeping_up` gives the ego's mean speed over the leader's
on the driven steps and the gap's 10th percentile, median and 90th percentile (and the median
margin over eq. (12)'s safe distance). One row per run and set in ``per_run.csv``;
``tables.md`` has the mean over seeds per system, label and set, and the target of issue 26
(a speed ratio of at least 95 %)::

    python -m studies.keeping_up --runs results/study/runs results/frarl_plus_hold/runs
        --labels ppo,frarl_plus_hold_smooth --out results/frarl_plus_hold/keeping_up
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import pandas as pd

from frarl.car_following.evaluation.keeping_up import KeepingUp, keeping_up
from studies.tables import final_policy_rollouts, run_key, select_runs, write_run_study

#: Issue 26 item 2: the ego's mean speed at least this share of the leader's.
TARGET_RATIO = 0.95
SETS = ("test", "random")


def run_rows(run: Path, sets: tuple[str, ...], n: int | None) -> list[dict]:
    """One run's rows: :class:`KeepingUp` of its final policy on each of ``sets``."""
    system, label, seed = run_key(run)
    rows = []
    for cfg, name, size, result in final_policy_rollouts(run, sets, n):
        measured: KeepingUp = keeping_up(result)
        rows.append(
            {
                "system": system,
                "label": label,
                "seed": seed,
                "standstill": cfg.env.standstill,
                "scenarios": name,
                "n": size,
                **measured.to_dict(),
            }
        )
    return rows


def markdown(per_run: pd.DataFrame) -> str:
    """Mean over seeds per system, label and set, with the speed-ratio target."""
    cols = ["speed_ratio", "ego_speed", "lead_speed", "gap_p10", "gap_median", "gap_p90"]
    cols.append("margin_median")
    keys = ["system", "label", "scenarios"]
    grouped = per_run.groupby(keys, sort=False)
    means, seeds = grouped[cols].mean(), grouped["seed"].count()
    lowest = grouped["speed_ratio"].min()
    header = "| system | label | set | seeds | " + " | ".join(cols) + " | lowest seed's ratio |"
    lines = [header, "|---" * (len(cols) + 5) + "|"]
    for key, row in means.iterrows():
        cells = " | ".join(f"{row[c]:.3f}" if c == "speed_ratio" else f"{row[c]:.1f}" for c in cols)
        verdict = "met" if lowest[key] >= TARGET_RATIO else "not met"
        lines.append(
            f"| {' | '.join(map(str, key))} | {seeds[key]} | {cells} | "
            f"{lowest[key]:.3f} ({verdict}: >= {TARGET_RATIO:.2f}) |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Measure every run, write ``per_run.csv`` and ``tables.md``."""
    parser = argparse.ArgumentParser(
        prog="python -m studies.keeping_up",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="folders of runs")
    parser.add_argument("--labels", default="", help="comma-separated labels (default: all)")
    parser.add_argument("--systems", default="ba,acc", help="comma-separated (default: both)")
    parser.add_argument("--sets", default=",".join(SETS), help="comma-separated: test,random")
    parser.add_argument("--n", type=int, default=None, help="a fixed subset (default: all)")
    parser.add_argument("--out", type=Path, required=True, help="results folder")
    args = parser.parse_args(argv)
    sets = tuple(name for name in args.sets.split(",") if name)
    if not sets or set(sets) - set(SETS):
        parser.error(f"--sets: expected names among {', '.join(SETS)}, got {args.sets!r}")
    if args.n is not None and args.n < 1:
        parser.error("--n must be positive")
    systems = {name for name in args.systems.split(",") if name}
    runs = select_runs(args.runs, args.labels, systems)
    if not runs:
        parser.error(f"no finished run folders of {args.systems} under the --runs folders")
    write_run_study(args.out, runs, lambda run: run_rows(run, sets, args.n), markdown)
    print(
        "rerun: python -m studies.keeping_up " + shlex.join(sys.argv[1:] if argv is None else argv)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
