"""The paper's study end to end (issue 7): PPO vs RARL vs FRARL on BA and ACC.

Run from the repository root. Stages (each resumable; ``all`` runs them in order)::

    python -m studies.study train    [--seeds 4] [--workers 2]  # sweep into runs/study
    python -m studies.study ablation [--workers 2]  # FRARL/ACC, mixing 0.5, 2 seeds
    python -m studies.study falsify  [--runs 3] [--budget 1000]  # every final policy
    python -m studies.study collect                             # results/study/
    python -m studies.study all

``train`` runs the grid systems x methods x seeds of ``configs/study_base.yaml`` with
:func:`frarl.sweep.run_sweep` (training, then evaluation on the full test and random sets),
seed-major (all six cells of seed 0 first), so a sweep cut off by the clock leaves complete
seeds. ``ablation`` trains FRARL on ACC with ``configs/study_acc_frarl_mixing_0.5.yaml``
into ``runs/study_ablation``. ``falsify`` runs :func:`frarl.training.post.falsify_run` on
every final policy.
``collect`` copies the final policies (with what ``frarl evaluate`` and ``frarl report`` need)
to ``results/study/runs/`` and writes there: ``per_seed.csv`` (one row per run and scenario
set), ``summary.csv`` / ``summary.json`` (mean and sample std over seeds, compute used),
``significance.csv`` (tests of the ordering over seeds), ``tables.md`` (the page's tables),
``curves_<system>_<set>.png`` (Figs. 4/5); ``summary.json`` also holds the deterministic
subset re-evaluation that ``tests/test_results_page.py`` repeats. Tables and statistics
live in :mod:`studies.tables`.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from studies.tables import (
    SETS,
    SYSTEMS,
    ablation_table,
    markdown_tables,
    per_seed_table,
    significance_table,
    summary_table,
)

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "study_base.yaml"
SWEEP = ROOT / "runs" / "study"
#: The ablation (FRARL on ACC, mixing ratio 0.5) and where it runs and is collected.
ABLATION_CONFIG = ROOT / "configs" / "study_acc_frarl_mixing_0.5.yaml"
ABLATION_SWEEP = ROOT / "runs" / "study_ablation"
RESULTS = ROOT / "results" / "study"
PAGE = ROOT / "docs" / "results.md"
#: The generated block of the page: ``collect`` rewrites what lies between these lines.
PAGE_MARKERS = (
    "<!-- study tables: begin (scripts/study.py collect) -->",
    "<!-- study tables: end -->",
)
#: Files of a run folder that the committed copy keeps (small; enough to evaluate and report).
KEPT_FILES = (
    "config.yaml",
    "status.json",
    "model.zip",
    "curves.csv",
    "falsification_log.csv",
    "evaluation/test.json",
    "evaluation/random.json",
    "falsification/summary.json",
    "falsification/depth.json",
)
#: The full-budget falsification result of a run (:func:`deepest_violation`).
DEPTH_FILE = "falsification/depth.json"
#: The run and subset size whose re-evaluation tests/test_results_page.py repeats.
CHECK_RUN = "ba_frarl/seed_0"
CHECK_N = 2000


def train(config: Path, sweep: Path, seeds: int, workers: int, **grid: str) -> None:
    """Train and evaluate a grid, seed-major, resuming whatever a previous call left.

    ``grid`` may restrict ``methods`` and ``systems`` (comma-separated, default all).
    """
    from frarl.sweep import plan_sweep, run_sweep
    from frarl.training.config import load_config

    tasks = plan_sweep(load_config(config), sweep, seeds=seeds, **grid)
    tasks.sort(key=lambda t: t.config["seed"])  # stable: systems/methods keep their order
    print(f"study: {len(tasks)} runs on {workers} worker(s)", file=sys.stderr, flush=True)
    run_sweep(tasks, sweep, workers=workers, report=lambda m: print(m, flush=True))


def finished_runs(root: Path) -> list[Path]:
    """Run folders under ``root`` that finished training and have both full-set evaluations."""
    runs = []
    for config in sorted(root.glob("*/seed_*/config.yaml")):
        run = config.parent
        status = json.loads((run / "status.json").read_text(encoding="utf-8"))
        evaluated = all((run / "evaluation" / f"{s}.json").is_file() for s in SETS)
        if status.get("state") == "finished" and evaluated:
            runs.append(run)
    return runs


def falsify(sweep: Path, runs: int, budget: int) -> None:
    """Falsify every finished policy: ``runs`` cross-entropy runs of ``budget`` simulations.

    Each falsifier run (seed 0..runs-1, the same for every policy) stops at its first
    counterexample of the ``safety`` spec, eq. (9); a robust policy survives all of them.
    Then :func:`deepest_violation` spends the same budget per seed without stopping, into
    ``falsification/depth.json``.
    """
    from frarl.training.post import falsify_run

    for run in finished_runs(sweep):
        summary_file = run / "falsification" / "summary.json"
        if summary_file.is_file() and (run / DEPTH_FILE).is_file():
            done = json.loads(summary_file.read_text(encoding="utf-8"))
            if done["n_runs"] == runs and done["budget"] == budget:
                continue
        s = falsify_run(run, runs=runs, budget=budget, method="cross-entropy", force=True)
        deep = deepest_violation(run, budget, runs)
        (run / DEPTH_FILE).write_text(json.dumps(deep, indent=2) + "\n", encoding="utf-8")
        print(
            f"{run.relative_to(sweep)}: falsified {s['n_falsified']}/{s['n_runs']} "
            f"({s['simulations']} simulations to the first counterexamples), full-budget "
            f"min robustness {deep['min_robustness']:.4g}",
            flush=True,
        )


def deepest_violation(run: Path, budget: int, seeds: int) -> dict:
    """Minimise the safety robustness of ``run``'s policy over the whole budget, ``seeds`` times.

    Unlike :func:`frarl.training.post.falsify_run`, which stops at the first counterexample
    (so its robustness is that of the first one found), each cross-entropy run here spends all
    ``budget`` simulations on min_{x0, u} rho(phi, y(x0, u), 0), eq. (7): how far below zero
    the policy can be pushed, comparable across policies.
    """
    from frarl.training.envs import closed_loop_system, search_space, spec_for
    from frarl.training.post import load_run_policy
    from mtlfalsify.falsify.run import falsify as search

    cfg, model = load_run_policy(run)
    system = closed_loop_system(model, cfg.system)
    space, spec = search_space(cfg.falsification), spec_for(cfg)
    found = [
        search(system, spec, space, budget=budget, seed=s, stop_on_falsification=False)
        for s in range(seeds)
    ]
    return {
        "schema_version": 1,
        "method": "cross-entropy",
        "budget": budget,
        "stop_on_falsification": False,
        "robustness": [r.robustness for r in found],
        "min_robustness": min(r.robustness for r in found),
        "n_falsified": sum(r.falsified for r in found),
        "n_runs": seeds,
    }


def copy_policies(source: Path, target: Path) -> list[Path]:
    """Copy :data:`KEPT_FILES` of every finished run under ``source``; return the copies."""
    copies = []
    for run in finished_runs(source):
        dest = target / run.relative_to(source)
        for name in KEPT_FILES:
            if (run / name).is_file():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(run / name, dest / name)
        copies.append(dest)
    return copies


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else the platform's processor."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def compute_used(source: Path) -> dict:
    """Wall time of the sweep from its files, training time per run, and the machine.

    The sweep's wall time runs from the first run folder's creation (its ``config.yaml``) to
    the last full-set evaluation written; per-run training time is SB3's ``time/time_elapsed``
    at the last iteration (``progress.csv``; it restarts on a resume, so it is a lower bound).
    """
    configs = list(source.glob("*/seed_*/config.yaml"))
    evaluations = list(source.glob("*/seed_*/evaluation/*.json"))
    train_s = []
    for progress in source.glob("*/seed_*/progress.csv"):
        elapsed = pd.read_csv(progress, usecols=["time/time_elapsed"])["time/time_elapsed"]
        train_s.append(float(elapsed.dropna().iloc[-1]))
    start = min(p.stat().st_mtime for p in configs)
    end = max(p.stat().st_mtime for p in evaluations)
    return {
        "sweep_wall_time_s": round(end - start, 1),
        "training_time_s_per_run_mean": round(float(np.mean(train_s)), 1),
        "training_time_s_total": round(float(np.sum(train_s)), 1),
        "machine": f"{cpu_model()}, {os.cpu_count()} cores (shared with other jobs), "
        f"Python {platform.python_version()}",
    }


def subset_check(results: Path, run: str, n: int) -> dict:
    """Re-evaluate ``run`` on the first ``n`` scenarios of each set (no spec monitoring).

    A deterministic quantity: the deterministic policy on fixed scenarios (fixed gaps), one
    batch of ``n`` cars, so the collision and reverse counts are exact integers.
    """
    from frarl.evaluation import evaluate
    from frarl.training.data import scenario_set
    from frarl.training.post import load_run_policy

    cfg, model = load_run_policy(results / "runs" / run)
    out: dict = {"run": run, "n": n}
    for name in SETS:
        m = evaluate(model, scenario_set(cfg.env, name)[:n], system=cfg.system, specs=False)
        out[name] = {
            "collisions": round(m.collision_rate * n),
            "reverses": round(m.reverse_rate * n),
            "mean_reward": m.mean_reward,
            "mean_safe_distance_violations": m.mean_safe_distance_violations,
        }
    return out


def update_page(page: Path, tables: str) -> bool:
    """Replace the generated block of ``page`` (between :data:`PAGE_MARKERS`) with ``tables``.

    Returns:
        False (and leaves the page alone) if the page or its markers are missing.
    """
    if not page.is_file():
        return False
    text = page.read_text(encoding="utf-8")
    begin, end = PAGE_MARKERS
    if begin not in text or end not in text:
        return False
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    page.write_text(f"{head}{begin}\n{tables}{end}{tail}", encoding="utf-8")
    return True


def collect(sweep: Path, results: Path) -> None:
    """Copy the final policies of ``sweep`` and write every results file into ``results``."""
    import matplotlib.pyplot as plt

    from frarl.reporting import find_runs, plot_learning_curves

    results.mkdir(parents=True, exist_ok=True)
    runs = copy_policies(sweep, results / "runs")
    per_seed = per_seed_table(runs)
    per_seed.to_csv(results / "per_seed.csv", index=False)
    summary = summary_table(per_seed)
    summary.to_csv(results / "summary.csv", index=False)
    significance = significance_table(per_seed)
    significance.to_csv(results / "significance.csv", index=False)
    summaries = find_runs([results / "runs"])
    for system, name in itertools.product(SYSTEMS, SETS):
        fig = plot_learning_curves(summaries, system, name)
        fig.savefig(results / f"curves_{system}_{name}.png", dpi=100)
        plt.close(fig)
    check = (
        subset_check(results, CHECK_RUN, CHECK_N)
        if (results / "runs" / CHECK_RUN).is_dir()
        else None
    )
    tables = markdown_tables(per_seed, significance, check)
    ablation_runs = (
        copy_policies(ABLATION_SWEEP, results / "ablation") if ABLATION_SWEEP.is_dir() else []
    )
    if ablation_runs:
        ablation = per_seed_table(ablation_runs)
        ablation.to_csv(results / "ablation_per_seed.csv", index=False)
        tables += "\n### Ablation: FRARL on ACC with mixing ratio 0.5\n\n"
        tables += ablation_table(per_seed, ablation)
    (results / "tables.md").write_text(tables, encoding="utf-8")
    page = {
        "config": str(CONFIG.relative_to(ROOT)),
        "runs": len(runs),
        "compute": compute_used(sweep),
        "summary": json.loads(summary.to_json(orient="records")),
        "subset_check": check,
    }
    (results / "summary.json").write_text(json.dumps(page, indent=2) + "\n", encoding="utf-8")
    if results.resolve() == RESULTS and update_page(PAGE, tables):
        print(f"updated the tables of {PAGE.relative_to(ROOT)}")
    print(f"{len(runs)} runs collected into {results}")


def main(argv: list[str] | None = None) -> int:
    """Parse the stage and run it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stage", choices=("train", "ablation", "falsify", "collect", "all"))
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3, help="falsifier runs per policy")
    parser.add_argument("--budget", type=int, default=1000, help="simulations per falsifier run")
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="sweep folder (falsify, collect)")
    parser.add_argument("--results", type=Path, default=RESULTS, help="output of collect")
    args = parser.parse_args(argv)
    if args.stage in ("train", "all"):
        train(CONFIG, SWEEP, args.seeds, args.workers)
    if args.stage in ("ablation", "all"):
        seeds = min(args.seeds, 2)  # the ablation is a probe, not the study
        train(ABLATION_CONFIG, ABLATION_SWEEP, seeds, args.workers, methods="frarl", systems="acc")
    if args.stage in ("falsify", "all"):
        for sweep in (args.sweep, ABLATION_SWEEP):
            if sweep.is_dir():
                falsify(sweep, args.runs, args.budget)
    if args.stage in ("collect", "all"):
        collect(args.sweep, args.results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
