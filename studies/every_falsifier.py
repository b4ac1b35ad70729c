"""Every falsifier of the registry against committed car-following policies (issue 26 item 2).

For each run folder, each falsifier (default: every name of
:func:`mtlfalsify.falsify.registry.available_falsifiers`) and each search space (``train``:
the config's; ``rich``: issue 12's), it runs ``frarl falsify RUN --runs R --budget B --method M
--space S --seed SEED --out RUN/attack/<M>_<S>``, the command a user would run, and reads back
its ``summary.json``. A cell whose summary exists is not rerun (an interrupted study resumes);
a summary written with other settings is refused (exit 2). Writes ``OUT/cells.csv`` (one row
per run x falsifier x space) and ``OUT/tables.md`` (per falsifier and space: the falsified
runs over all seeds and the least robustness), and prints the rerun command::

    python -m studies.every_falsifier \
        --runs results/frarl_plus_hold/runs/acc_frarl_plus_portfolio_certified/seed_* \
        --out results/frarl_plus_hold/every_falsifier
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from frarl.cli import main as frarl_main
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.falsify.registry import available_falsifiers

SPACES = ("train", "rich")


def attack(run: Path, method: str, space: str, args: argparse.Namespace) -> dict:
    """One cell: ``frarl falsify`` unless its summary exists; its summary (checked)."""
    out = run / "attack" / f"{method}_{space}"
    summary = out / "summary.json"
    if not summary.is_file():
        argv = ["falsify", str(run), "--runs", str(args.falsify_runs), "--budget",
                str(args.budget), "--method", method, "--space", space, "--seed",
                str(args.seed), "--out", str(out)]  # fmt: skip
        code = frarl_main(argv)
        if code not in (0, 1):  # 1: a violation was found, a result like 0
            raise SystemExit(f"frarl {shlex.join(argv)} exited {code}")
    found = json.loads(summary.read_text(encoding="utf-8"))
    wanted = {"method": method, "space": space, "budget": args.budget, "n_runs": args.falsify_runs}
    stale = {k: found.get(k) for k, v in wanted.items() if found.get(k) != v}
    if stale:
        print(f"{summary}: written with {stale}, not {wanted}; remove it to rerun", file=sys.stderr)
        raise SystemExit(2)
    return {
        "run": str(run),
        "method": method,
        "space": space,
        "falsified": int(found["n_falsified"]),
        "runs": int(found["n_runs"]),
        "min_robustness": float(found["min_robustness"]),
        "simulations": int(found["simulations"]),
    }


def tables(cells: pd.DataFrame) -> str:
    """Per falsifier and space: falsified runs over every seed, least robustness, seeds broken."""
    lines = [
        "| falsifier | space | falsified runs | seeds broken | least robustness | simulations |",
        "|---|---|---|---|---|---|",
    ]
    for (method, space), rows in cells.groupby(["method", "space"], sort=False):
        broken = int((rows["falsified"] > 0).sum())
        lines.append(
            f"| {method} | {space} | {rows['falsified'].sum()}/{rows['runs'].sum()} | "
            f"{broken}/{len(rows)} | {rows['min_robustness'].min():.4g} | "
            f"{rows['simulations'].sum():,} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Attack every (run, falsifier, space) cell, then write and print the tables."""
    parser = argparse.ArgumentParser(prog="python -m studies.every_falsifier", description=__doc__)
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="run folders")
    parser.add_argument("--methods", nargs="+", default=available_falsifiers())
    parser.add_argument("--spaces", nargs="+", default=list(SPACES), choices=SPACES)
    parser.add_argument("--falsify-runs", type=int, default=3)
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=202, help="a seed no training round used")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    rows = [
        attack(run, method, space, args)
        for method in args.methods
        for run in args.runs
        for space in args.spaces
    ]
    cells = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "cells.csv", cells.to_csv(index=False), overwrite=True)
    text = tables(cells)
    atomic_write_text(args.out / "tables.md", text, overwrite=True)
    print(text)
    rerun = ["python", "-m", "studies.every_falsifier", "--runs", *map(str, args.runs),
             "--methods", *args.methods, "--spaces", *args.spaces, "--falsify-runs",
             str(args.falsify_runs), "--budget", str(args.budget), "--seed", str(args.seed),
             "--out", str(args.out)]  # fmt: skip
    print(f"rerun: {shlex.join(rerun)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
