"""The safety-shield baseline over the committed FRARL policies, both standstill worlds.

Issue 12 asks for the shield of :mod:`frarl.car_following.shield` as a clearly labelled baseline
beside FRARL, never mixed into FRARL's numbers. ``results/shield/measure.sh ba|acc`` runs
``frarl falsify --shield`` (3 runs, budget 1000, spaces ``train`` and ``rich``) and
``frarl evaluate --shield`` (``test`` and ``random``) on copies of the runs
``results/study/runs/{ba,acc}_frarl/seed_*`` under ``results/shield/runs/``, in the ``hold``
and ``reverse`` worlds; this script only reads those outputs (and, for comparison, the plain
policies' committed results of the same measurement under ``results/study/runs/``)::

    python -m studies.shield [--runs results/shield/runs] [--plain results/study/runs]
        [--out results/shield]

It writes ``per_seed.csv`` (one row per system, seed, world and policy: plain or shield) and
``tables.md`` (per system and world, the mean over seeds; falsified runs summed over seeds).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from frarl.car_following.envs.dynamics import STANDSTILL_MODES
from frarl.car_following.training.world import evaluation_name
from frarl.training.config import load_config
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError
from studies.tables import run_key

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "results" / "shield" / "runs"
PLAIN = ROOT / "results" / "study" / "runs"
OUT = ROOT / "results" / "shield"
SPACES = ("train", "rich")
SETS = ("test", "random")
#: ``measure.sh``'s falsification: runs per space and simulations per run.
N_RUNS, BUDGET = 3, 1000
#: The plain policies' ``frarl falsify --out`` folders in the study, per (space, world).
PLAIN_FALSIFICATION = {
    ("train", "hold"): "falsification_train_hold",
    ("rich", "hold"): "falsification_rich_hold",
    ("rich", "reverse"): "falsification_rich",
    ("train", "reverse"): "falsification",
}


def shield_folder(space: str, world: str) -> str:
    """The ``--out`` folder name ``measure.sh`` gives ``frarl falsify --shield``."""
    return f"falsification_{space}_{world}_shield"


def read_json(path: Path) -> dict | None:
    """The JSON object at ``path``, or None if the file is not there (not measured yet)."""
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def cell(run: Path, world: str, shield: bool, budget: int, n_runs: int) -> dict | None:
    """One (run, world, policy) row, or None unless every measurement of it is there.

    A plain falsification counts only if it used the same budget and number of runs as the
    shielded one (the study's reverse-world ``train`` folder predates the measurement).
    """
    cfg = load_config(run / "config.yaml")
    row: dict = {"world": world, "policy": "shield" if shield else "plain"}
    for space in SPACES:
        name = shield_folder(space, world) if shield else PLAIN_FALSIFICATION[(space, world)]
        summary = read_json(run / name / "summary.json")
        if summary is None or (summary["budget"], summary["n_runs"]) != (budget, n_runs):
            return None
        if summary.get("standstill", "reverse") != world or summary.get("shield", False) != shield:
            raise ConfigError(f"{run / name}: not the {world} world's {row['policy']} policy")
        row[f"{space}_falsified"] = summary["n_falsified"]
        row[f"{space}_n_runs"] = summary["n_runs"]
        row[f"{space}_min_robustness"] = summary["min_robustness"]
    for name in SETS:
        metrics = read_json(
            run / "evaluation" / f"{evaluation_name(cfg, name, world, shield)}.json"
        )
        if metrics is None:
            return None
        row[f"{name}_collision_rate"] = metrics["collision_rate"]
        row[f"{name}_reverse_rate"] = metrics["reverse_rate"]
        row[f"{name}_mean_reward"] = metrics["mean_reward"]
    return row


def collect(runs: Path, plain: Path) -> pd.DataFrame:
    """Every measured row: the shielded policy under ``runs``, the plain one under ``plain``."""
    rows = []
    for run in sorted(p.parent for p in runs.glob("*_*/seed_*/config.yaml")):
        system, method, seed = run_key(run)
        for world in STANDSTILL_MODES:
            shielded = cell(run, world, True, BUDGET, N_RUNS)
            if shielded is None:
                continue
            found = [shielded]
            twin = plain / run.parent.name / run.name
            unshielded = cell(twin, world, False, BUDGET, N_RUNS) if twin.is_dir() else None
            found += [unshielded] if unshielded is not None else []
            rows += [{"system": system, "method": method, "seed": seed, **r} for r in found]
    return pd.DataFrame(rows)


def markdown(per_seed: pd.DataFrame) -> str:
    """Per system and world: falsified runs (all seeds), min robustness, rates, reward."""
    lines = [
        "Falsified: runs with a counterexample of 3 per seed, summed over seeds (budget 1000);",
        "min rho: the lowest robustness any run reached; rates and reward: mean over seeds",
        "(full test / random sets). The shield is a baseline, not FRARL.",
        "",
    ]
    for (system, world), rows in per_seed.groupby(["system", "world"], sort=False):
        lines += [
            f"### {system.upper()}, standstill {world}",
            "",
            "| policy | seeds | train falsified | rich falsified | min rho train | min rho rich "
            "| test coll. | test rev. | random coll. | random rev. | test reward | random reward |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for policy, r in rows.groupby("policy", sort=False):
            label = "FRARL + shield (baseline)" if policy == "shield" else "FRARL"
            cells = [label, str(len(r))]
            for space in SPACES:
                cells.append(f"{r[f'{space}_falsified'].sum()}/{r[f'{space}_n_runs'].sum()}")
            cells += [f"{r[f'{space}_min_robustness'].min():.4g}" for space in SPACES]
            for name in SETS:
                cells += [
                    f"{100 * r[f'{name}_collision_rate'].mean():.3f}%",
                    f"{100 * r[f'{name}_reverse_rate'].mean():.3f}%",
                ]
            cells += [f"{r[f'{name}_mean_reward'].mean():.4f}" for name in SETS]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Read the measurements, write ``per_seed.csv`` and ``tables.md``, print the tables."""
    parser = argparse.ArgumentParser(prog="python -m studies.shield", description=__doc__)
    parser.add_argument("--runs", type=Path, default=RUNS, help="the shielded measurements")
    parser.add_argument("--plain", type=Path, default=PLAIN, help="the plain policies' runs")
    parser.add_argument("--out", type=Path, default=OUT, help="results folder")
    args = parser.parse_args(argv)
    per_seed = collect(args.runs, args.plain)
    if per_seed.empty:
        parser.error(f"no measured runs under {args.runs} (run results/shield/measure.sh)")
    per_seed = per_seed.sort_values(["system", "world", "policy", "seed"], kind="stable")
    table = markdown(per_seed)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "per_seed.csv", per_seed.to_csv(index=False), overwrite=True)
    atomic_write_text(args.out / "tables.md", table, overwrite=True)
    print(table)
    print(
        f"rerun: python -m studies.shield --runs {args.runs} --plain {args.plain} --out {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
