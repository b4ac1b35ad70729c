"""Issue 12's measurements of FRARL+ (and of the policies it is compared with): the four targets.

For every run folder ``<system>_<label>/seed_<k>`` under ``--runs`` (runs trained with
``frarl train configs/{ba,acc}_frarl_plus.yaml --seed K``, the control
``configs/study_ba_frarl_continue.yaml``, or the committed ``results/study/runs``):

1. falsification, per search space (``train``, ``rich``:
   :data:`frarl.car_following.training.envs.SPACES`):
   ``frarl falsify RUN --runs 3 --budget 1000 --space S`` (each run stops at its first
   counterexample; into ``RUN/falsification_<S>/``), and with ``--depth-budget B`` one cross-entropy
   run that spends all B simulations on the lowest robustness
   (``RUN/falsification_depth_<S>.json``);
2. test/random collisions and reverses: the run's ``evaluation/{test,random}.json`` (written by
   ``frarl train``'s final evaluation or ``frarl evaluate``);
3. held-out families: ``python -m studies.heldout --runs RUNS`` (run separately);
4. reward and safe-distance violations: as 2.

Each run is measured in the world it was trained in (``env.standstill``); ``--both-worlds``
also measures it in the other one (``frarl falsify/evaluate --standstill``: results beside the
run's own, suffixed ``_<standstill>``; the full-budget run only in the run's own world), one
row per (run, world) with a ``standstill`` column.

It writes ``per_seed.csv`` and ``tables.md`` under ``--out``; ``--ablation A,B`` adds the exact
one-sided Mann-Whitney test (:func:`studies.tables.exact_mwu_p`) that label A is below label B,
per system and quantity (repeat it for several pairs). Falsification results are cached in
the run folders (a rerun skips them)::

    python -m studies.frarl_plus --runs runs_i12 --depth-budget 5000 --out results/frarl_plus
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from mtlfalsify.atomic import atomic_write_text
from studies.tables import exact_mwu_p, run_folders, run_key

SPACES = ("train", "rich")
SETS = ("test", "random")
#: Lower is better for each; tested in the ablation (with the held-out families' failure
#: rates, ``heldout_<family>``, when ``--heldout`` gives them).
ABLATION_QUANTITIES = (
    "failure_rate",
    "reward_loss",
    "mean_safe_distance_violations",
    "falsified_train",
    "falsified_rich",
    "depth_5000_train",
    "depth_5000_rich",
)


def trained_world(run: Path) -> str:
    """The standstill model ``run`` was trained in (``reverse`` without a config)."""
    config = run / "config.yaml"
    if not config.is_file():
        return "reverse"
    from frarl.training.config import load_config

    return load_config(config).env.standstill


def worlds(run: Path, both: bool) -> list[str]:
    """The standstill models to measure ``run`` in: its own first, then the other if ``both``."""
    own = trained_world(run)
    return [own, *(["hold" if own == "reverse" else "reverse"] if both else [])]


def suffix(run: Path, world: str) -> str:
    """The file-name suffix of ``world``'s results in ``run`` ("" for its own world)."""
    return "" if world == trained_world(run) else f"_{world}"


def measure(run: Path, depth_budget: int, world: str) -> None:
    """Falsify ``run``'s policy in every space and evaluate it, in ``world`` (cached)."""
    from frarl.training.post import evaluate_run, falsify_run

    tail = suffix(run, world)
    for space in SPACES:
        folder = run / f"falsification_{space}{tail}"
        if not (folder / "summary.json").is_file():
            falsify_run(
                run, runs=3, budget=1000, space=space, folder=folder, force=True, standstill=world
            )
        depth = run / f"falsification_depth_{space}{tail}.json"
        if depth_budget and not depth.is_file():
            result = deepest(run, space, depth_budget, world)
            atomic_write_text(depth, json.dumps(result, indent=2))
    for name in SETS:
        if tail and not (run / "evaluation" / f"{name}{tail}.json").is_file():
            evaluate_run(run, name, standstill=world)


def deepest(run: Path, space: str, budget: int, world: str | None = None) -> dict:
    """One cross-entropy run (seed 0) spending all ``budget`` simulations: the lowest robustness.

    In the standstill model ``world`` (default: the run's own).
    """
    from frarl.car_following.training.envs import (
        closed_loop_system,
        search_space,
        spec_for,
        world_params,
    )
    from frarl.training.post import load_run_policy
    from mtlfalsify.falsify.run import falsify

    cfg, model = load_run_policy(run, standstill=world)
    system = closed_loop_system(model, cfg.system, world_params(cfg.env))
    result = falsify(
        system,
        spec_for(cfg),
        search_space(cfg.falsification, space),
        budget=budget,
        seed=0,
        stop_on_falsification=False,
    )
    return {
        "space": space,
        "standstill": cfg.env.standstill,
        "budget": budget,
        "robustness": result.robustness,
        "simulations": result.simulations,
    }


def _json(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


def per_seed(runs: list[Path], both: bool = False) -> pd.DataFrame:
    """One row per run and world measured: the four targets' numbers (NaN where not measured).

    ``standstill`` is the world of the row's numbers, ``trained`` the run's own.
    """
    rows = []
    for run in runs:
        system, label, seed = run_key(run)
        for world in worlds(run, both):
            tail = suffix(run, world)
            row: dict = {
                "system": system,
                "label": label,
                "seed": seed,
                "standstill": world,
                "trained": trained_world(run),
            }
            for name in SETS:
                m = _json(run / "evaluation" / f"{name}{tail}.json")
                for key in ("collision_rate", "reverse_rate", "mean_reward"):
                    row[f"{name}_{key}"] = m.get(key)
                row[f"{name}_violations"] = m.get("mean_safe_distance_violations")
            for space in SPACES:
                s = _json(run / f"falsification_{space}{tail}" / "summary.json")
                if not s and space == "train" and not tail:  # the committed study's output
                    s = _json(run / "falsification" / "summary.json")
                row[f"falsified_{space}"] = s.get("n_falsified")
                row[f"robustness_1000_{space}"] = s.get("min_robustness")
                depth = _json(run / f"falsification_depth_{space}{tail}.json")
                row[f"robustness_5000_{space}"] = depth.get("robustness")
            rows.append(row)
    frame = pd.DataFrame(rows)
    frame["failure_rate"] = sum(  # collision + reverse, mean of the test and random sets
        frame[f"{s}_collision_rate"] + frame[f"{s}_reverse_rate"] for s in SETS
    ) / len(SETS)
    frame["reward_loss"] = -(frame["test_mean_reward"] + frame["random_mean_reward"]) / 2
    frame["mean_safe_distance_violations"] = (
        frame["test_violations"] + frame["random_violations"]
    ) / 2
    for space in SPACES:  # how far below zero the full-budget run pushed it
        frame[f"depth_5000_{space}"] = -frame[f"robustness_5000_{space}"].astype(float)
    return frame


def with_heldout(frame: pd.DataFrame, files: list[Path]) -> pd.DataFrame:
    """Add ``heldout_<family>``: each run's failure rate there (in the row's world, no shield).

    ``files`` are ``per_run.csv`` of :mod:`studies.heldout`, whose ``method`` is the label.
    """
    rows = pd.concat([pd.read_csv(f) for f in files])
    rows = rows[~rows.shield.astype(bool)]
    keys = ["system", "method", "seed", "standstill"]
    wide = rows.pivot_table(index=keys, columns="scenarios", values="failure_rate")
    wide = wide.add_prefix("heldout_")
    wide.index = wide.index.set_names(["system", "label", "seed", "standstill"])
    return frame.merge(wide.reset_index(), on=["system", "label", "seed", "standstill"], how="left")


def _pct(value: float) -> str:
    return "-" if pd.isna(value) else f"{100 * value:.3f}%"


def _num(value: float) -> str:
    return "-" if pd.isna(value) else f"{value:.3g}"


def targets_markdown(frame: pd.DataFrame) -> str:
    """Per system and label: seeds, falsified runs, robustness, failures, reward (means)."""
    lines = [
        "| system | label | standstill | seeds | falsified train (of 3/seed) | falsified rich | "
        "min rob. 1000 train / rich | rob. 5000 train / rich | test coll. / rev. | "
        "random coll. / rev. | reward test / random | violations test |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = ["system", "label", "standstill"]
    for (system, label, world), g in frame.groupby(keys, sort=False):

        def total(col: str, g: pd.DataFrame = g) -> str:
            values = g[col].dropna()
            return "-" if values.empty else f"{int(values.sum())}/{3 * len(values)}"

        def low(col: str, g: pd.DataFrame = g) -> str:
            return _num(g[col].min())

        lines.append(
            f"| {system.upper()} | {label} | {world} | {len(g)} | {total('falsified_train')} | "
            f"{total('falsified_rich')} | {low('robustness_1000_train')} / "
            f"{low('robustness_1000_rich')} | {low('robustness_5000_train')} / "
            f"{low('robustness_5000_rich')} | {_pct(g.test_collision_rate.mean())} / "
            f"{_pct(g.test_reverse_rate.mean())} | {_pct(g.random_collision_rate.mean())} / "
            f"{_pct(g.random_reverse_rate.mean())} | {_num(g.test_mean_reward.mean())} / "
            f"{_num(g.random_mean_reward.mean())} | {_num(g.test_violations.mean())} |"
        )
    return "\n".join(lines) + "\n"


def ablation_markdown(frame: pd.DataFrame, better: str, worse: str) -> str:
    """Exact one-sided Mann-Whitney p that ``better``'s seeds are below ``worse``'s.

    Per system and world: both labels' rows measured in the same standstill model.
    """
    lines = [
        f"| system | standstill | quantity | {better} (mean) | {worse} (mean) | seeds | "
        f"p ({better} < {worse}) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (system, world), g in frame.groupby(["system", "standstill"], sort=False):
        a, b = g[g.label == better], g[g.label == worse]
        if a.empty or b.empty:
            continue
        heldout = [c for c in frame.columns if c.startswith("heldout_")]
        for q in (*ABLATION_QUANTITIES, *heldout):
            x, y = a[q].dropna().to_numpy(float), b[q].dropna().to_numpy(float)
            if not len(x) or not len(y):
                continue
            p = exact_mwu_p(x, y)
            lines.append(
                f"| {system.upper()} | {world} | {q} | {x.mean():.4g} | {y.mean():.4g} | "
                f"{len(x)} vs {len(y)} | {_num(p)} |"
            )
    return "\n".join(lines) + "\n"


#: The columns of the one-line-per-cell ablation summary (``--summary``).
SUMMARY_QUANTITIES = (
    "falsified_train",
    "falsified_rich",
    "failure_rate",
    "heldout_stop_and_go",
    "heldout_brake_pulses",
    "heldout_cut_in",
)


def ablation_summary_markdown(frame: pd.DataFrame, base: str, cells: list[str]) -> str:
    """One row per (world, cell): each quantity's mean and the exact p that ``base`` is lower.

    The compact form of :func:`ablation_markdown` for the results page; a quantity missing
    on a side shows "-".
    """
    quantities = [q for q in SUMMARY_QUANTITIES if q in frame.columns]
    lines = [
        "| system | standstill | cell | seeds | " + " | ".join(quantities) + " |",
        "|---|---|---|---|" + "---|" * len(quantities),
    ]
    for (system, world), g in frame.groupby(["system", "standstill"], sort=False):
        a = g[g.label == base]
        for cell in [base, *cells]:
            b = g[g.label == cell]
            if b.empty or b[quantities].isna().all().all():
                continue
            values = []
            for q in quantities:
                x, y = a[q].dropna().to_numpy(float), b[q].dropna().to_numpy(float)
                if not len(y):
                    values.append("-")
                elif cell == base or not len(x):
                    values.append(f"{y.mean():.3g}")
                else:
                    values.append(f"{y.mean():.3g} (p {exact_mwu_p(x, y):.2g})")
            lines.append(
                f"| {system.upper()} | {world} | {cell} | {len(b)} | " + " | ".join(values) + " |"
            )
    return "\n".join(lines) + "\n"


def write_curves(runs: list[Path], out: Path) -> list[Path]:
    """Learning curves per system and set, one line per label (:mod:`frarl.reporting`)."""
    import dataclasses
    import functools

    import matplotlib.pyplot as plt

    from frarl.reporting import load_run, plot_learning_curves
    from mtlfalsify.atomic import write_with

    labelled = [dataclasses.replace(load_run(r), method=run_key(r)[1]) for r in runs]
    labelled = [r for r in labelled if not r.curves.empty]  # (their t_f would widen the axes)
    written = []
    for system in dict.fromkeys(r.system for r in labelled):
        for scenarios in SETS:
            fig = plot_learning_curves(labelled, system, scenarios)
            path = out / f"curves_{system}_{scenarios}.png"
            write_with(path, functools.partial(fig.savefig, dpi=90), overwrite=True)
            plt.close(fig)
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """Falsify every run in both spaces (cached), then write per_seed.csv and tables.md."""
    parser = argparse.ArgumentParser(prog="python -m studies.frarl_plus", description=__doc__)
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="folders of runs")
    parser.add_argument("--out", type=Path, required=True, help="results folder")
    parser.add_argument("--depth-budget", type=int, default=0, help="0: no full-budget run")
    parser.add_argument("--labels", default="", help="comma-separated labels (default: all)")
    parser.add_argument("--no-falsify", action="store_true", help="tables from cached results")
    parser.add_argument(
        "--ablation", action="append", default=[], help="BETTER,WORSE labels to test (repeat)"
    )
    parser.add_argument("--curves", action="store_true", help="also the learning curves")
    parser.add_argument(
        "--summary", default="", help="BASE,CELL,...: one line per cell, p that BASE is lower"
    )
    parser.add_argument(
        "--both-worlds", action="store_true", help="also measure in the other standstill model"
    )
    parser.add_argument(
        "--heldout", type=Path, nargs="*", default=[], help="studies.heldout per_run.csv files"
    )
    args = parser.parse_args(argv)
    wanted = {x for x in args.labels.split(",") if x}
    runs = [
        r for root in args.runs for r in run_folders(root) if not wanted or run_key(r)[1] in wanted
    ]
    if not runs:
        parser.error(f"no run folders under {args.runs}")
    for i, run in enumerate(runs, 1):
        if not args.no_falsify:
            for world in worlds(run, args.both_worlds):  # the full-budget run: own world only
                depth = args.depth_budget if world == trained_world(run) else 0
                measure(run, depth, world)
            print(f"[{i}/{len(runs)}] {run}", file=sys.stderr, flush=True)
    frame = per_seed(runs, args.both_worlds)
    if args.heldout:
        frame = with_heldout(frame, args.heldout)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "per_seed.csv", frame.to_csv(index=False), overwrite=True)
    text = targets_markdown(frame)
    for pair in args.ablation:
        better, worse = pair.split(",")
        text += "\n" + ablation_markdown(frame, better, worse)
    if args.summary:
        base, *cells = args.summary.split(",")
        text += "\n" + ablation_summary_markdown(frame, base, cells)
    atomic_write_text(args.out / "tables.md", text, overwrite=True)
    if args.curves:
        write_curves(runs, args.out)
    print(text)
    rerun = f"python -m studies.frarl_plus --runs {' '.join(map(str, args.runs))} --out {args.out}"
    rerun += f" --depth-budget {args.depth_budget}" if args.depth_budget else ""
    rerun += f" --labels {args.labels}" if args.labels else ""
    rerun += " --both-worlds" if args.both_worlds else ""
    rerun += "".join(f" --ablation {pair}" for pair in args.ablation)
    rerun += f" --summary {args.summary}" if args.summary else ""
    rerun += f" --heldout {' '.join(map(str, args.heldout))}" if args.heldout else ""
    print(f"rerun: {rerun}{' --no-falsify' if args.no_falsify else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
