"""The paper's study end to end (issue 7): PPO vs RARL vs FRARL on BA and ACC.

Stages (each resumable; ``all`` runs them in order)::

    python scripts/study.py train   [--seeds 4] [--workers 2]   # sweep into runs/study
    python scripts/study.py falsify [--runs 3] [--budget 1000]  # every final policy
    python scripts/study.py collect                             # results/study/
    python scripts/study.py all

``train`` runs the grid systems x methods x seeds of ``configs/study.yaml`` with
:func:`frarl.sweep.run_sweep` (training, then evaluation on the full test and random sets),
seed-major (all six cells of seed 0 first), so a sweep cut off by the clock leaves complete
seeds. ``falsify`` runs :func:`frarl.training.post.falsify_run` on every final policy.
``collect`` copies the final policies (with what ``frarl evaluate`` and ``frarl report`` need)
to ``results/study/runs/`` and writes there: ``per_seed.csv`` (one row per run and scenario
set), ``summary.csv`` / ``summary.json`` (mean and sample std over seeds, compute used),
``significance.csv`` (tests of the ordering over seeds), ``tables.md`` (the page's tables),
``curves_<system>_<set>.png`` (Figs. 4/5); ``summary.json`` also holds the deterministic
subset re-evaluation that ``tests/test_results_page.py`` repeats.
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

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "study.yaml"
SWEEP = ROOT / "runs" / "study"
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
)
#: The run and subset size whose re-evaluation tests/test_results_page.py repeats.
CHECK_RUN = "ba_frarl/seed_0"
CHECK_N = 2000
#: Paper's Tables II (HighD) and III (random): (reverse, collision) in percent.
PAPER = {
    "test": {
        ("ba", "ppo"): (0.34, 4.59),
        ("ba", "rarl"): (0.009, 2.70),
        ("ba", "frarl"): (0.0, 0.015),
        ("acc", "ppo"): (0.005, 0.24),
        ("acc", "rarl"): (0.0, 0.17),
        ("acc", "frarl"): (0.0, 0.0),
    },
    "random": {
        ("ba", "ppo"): (0.40, 6.05),
        ("ba", "rarl"): (0.026, 3.59),
        ("ba", "frarl"): (0.0018, 0.025),
        ("acc", "ppo"): (0.028, 0.33),
        ("acc", "rarl"): (0.013, 0.26),
        ("acc", "frarl"): (0.0, 0.0),
    },
}
METHODS = ("ppo", "rarl", "frarl")
SYSTEMS = ("ba", "acc")
SETS = ("test", "random")
#: Per-seed quantities tested for the ordering (lower is better for all of them).
TESTED = ("failure_rate", "collision_rate", "reverse_rate", "mean_safe_distance_violations")


def train(seeds: int, workers: int) -> None:
    """Train and evaluate the grid, seed-major, resuming whatever a previous call left."""
    from frarl.sweep import plan_sweep, run_sweep
    from frarl.training.config import load_config

    tasks = plan_sweep(load_config(CONFIG), SWEEP, seeds=seeds)
    tasks.sort(key=lambda t: t.config["seed"])  # stable: systems/methods keep their order
    print(f"study: {len(tasks)} runs on {workers} worker(s)", file=sys.stderr, flush=True)
    run_sweep(tasks, SWEEP, workers=workers, report=lambda m: print(m, flush=True))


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
    """
    from frarl.training.post import falsify_run

    for run in finished_runs(sweep):
        summary_file = run / "falsification" / "summary.json"
        if summary_file.is_file():
            done = json.loads(summary_file.read_text(encoding="utf-8"))
            if done["n_runs"] == runs and done["budget"] == budget:
                continue
        s = falsify_run(run, runs=runs, budget=budget, method="cross-entropy", force=True)
        print(
            f"{run.relative_to(sweep)}: falsified {s['n_falsified']}/{s['n_runs']}, "
            f"min robustness {s['min_robustness']:.4g}, {s['simulations']} simulations",
            flush=True,
        )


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


def per_seed_table(runs: list[Path]) -> pd.DataFrame:
    """One row per run and scenario set: the final metrics and the falsification outcome.

    ``failure_rate`` = collision_rate + reverse_rate (disjoint: an episode ends at its first
    failure), i.e. the rate of scenarios that violate the safety spec's failure cases.
    """
    import yaml

    rows = []
    for run in runs:
        cfg = yaml.safe_load((run / "config.yaml").read_text(encoding="utf-8"))
        fals_file = run / "falsification" / "summary.json"
        fals = json.loads(fals_file.read_text(encoding="utf-8")) if fals_file.is_file() else {}
        for name in SETS:
            m = json.loads((run / "evaluation" / f"{name}.json").read_text(encoding="utf-8"))
            rows.append(
                {
                    "system": cfg["system"],
                    "method": cfg["method"],
                    "seed": int(cfg["seed"]),
                    "scenarios": name,
                    "steps": m["steps"],
                    "n_episodes": m["n_episodes"],
                    "collision_rate": m["collision_rate"],
                    "reverse_rate": m["reverse_rate"],
                    "failure_rate": m["collision_rate"] + m["reverse_rate"],
                    "mean_reward": m["mean_reward"],
                    "mean_safe_distance_violations": m["mean_safe_distance_violations"],
                    "safety_min_robustness": m["robustness"]["safety"]["min"],
                    "falsifier_runs": fals.get("n_runs"),
                    "falsified_runs": fals.get("n_falsified"),
                    "falsifier_min_robustness": fals.get("min_robustness"),
                }
            )
    return pd.DataFrame(rows)


def summary_table(per_seed: pd.DataFrame) -> pd.DataFrame:
    """Mean and sample std (ddof=1) over seeds per system, method and scenario set."""
    value_columns = per_seed.columns.difference(["system", "method", "seed", "scenarios"])
    grouped = per_seed.groupby(["system", "method", "scenarios"], sort=False)[list(value_columns)]
    out = grouped.agg(["mean", "std"])
    out.columns = [f"{col}_{stat}" for col, stat in out.columns]
    out.insert(0, "n_seeds", grouped.size())
    return out.reset_index()


def exact_mwu_p(x: np.ndarray, y: np.ndarray) -> float:
    """Exact one-sided p-value of the Mann-Whitney U test for "x tends to be below y".

    U = sum over pairs of [x_i < y_j] + 0.5 [x_i == y_j] (ties count half); the p-value is the
    fraction of the C(n+m, n) relabellings of the pooled sample whose U is >= the observed one
    (exact under H0: exchangeable labels; valid with ties, unlike the normal approximation).
    """
    pooled = np.concatenate([x, y])

    def u_stat(a: np.ndarray, b: np.ndarray) -> float:
        diff = a[:, None] - b[None, :]
        return float((diff < 0).sum() + 0.5 * (diff == 0).sum())

    observed = u_stat(x, y)
    splits = list(itertools.combinations(range(len(pooled)), len(x)))
    hits = 0
    for idx in splits:
        mask = np.zeros(len(pooled), dtype=bool)
        mask[list(idx)] = True
        hits += u_stat(pooled[mask], pooled[~mask]) >= observed - 1e-12
    return hits / len(splits)


def significance_table(per_seed: pd.DataFrame) -> pd.DataFrame:
    """One-sided tests over seeds that FRARL (and RARL) are below the others, per quantity.

    For each system, scenario set, quantity of :data:`TESTED` and pair (better, worse) in
    (FRARL, PPO), (FRARL, RARL), (RARL, PPO): the exact Mann-Whitney U p-value
    (:func:`exact_mwu_p`) and Welch's t-test p-value (``alternative='less'``; NaN when both
    samples are constant).
    """
    from scipy import stats

    rows = []
    for (system, name), group in per_seed.groupby(["system", "scenarios"], sort=False):
        for quantity in TESTED:
            for better, worse in (("frarl", "ppo"), ("frarl", "rarl"), ("rarl", "ppo")):
                x = group.loc[group["method"] == better, quantity].to_numpy(float)
                y = group.loc[group["method"] == worse, quantity].to_numpy(float)
                if len(x) == 0 or len(y) == 0:
                    continue
                constant = np.ptp(np.concatenate([x, y])) == 0 or (np.ptp(x) + np.ptp(y)) == 0
                welch = (
                    float("nan")
                    if constant
                    else stats.ttest_ind(x, y, equal_var=False, alternative="less").pvalue
                )
                rows.append(
                    {
                        "system": system,
                        "scenarios": name,
                        "quantity": quantity,
                        "hypothesis": f"{better} < {worse}",
                        "n_better": len(x),
                        "n_worse": len(y),
                        "mean_better": x.mean(),
                        "mean_worse": y.mean(),
                        "mwu_exact_p": exact_mwu_p(x, y),
                        "welch_p": float(welch),
                    }
                )
    return pd.DataFrame(rows)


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


def _cell(values: pd.Series, scale: float = 100.0, unit: str = "%") -> str:
    """``mean ± std`` over seeds (std with ddof=1), scaled (percent by default)."""
    mean, std = scale * values.mean(), scale * values.std(ddof=1)
    return f"{mean:.3g}{unit} ± {std:.2g}{unit}" if len(values) > 1 else f"{mean:.3g}{unit}"


def markdown_tables(per_seed: pd.DataFrame, significance: pd.DataFrame, check: dict | None) -> str:
    """The page's tables: rates beside the paper's, other metrics, falsification, tests.

    ``check`` (from :func:`subset_check`) adds the subset table that the page test repeats.
    """
    parts = []
    for name, title in (("test", "Table II (HighD test)"), ("random", "Table III (random)")):
        parts.append(f"### Unsafe behaviour on the {name} scenarios (paper: {title})\n")
        parts.append(
            "| System | Method | seeds | reverse (ours) | reverse (paper) "
            "| collision (ours) | collision (paper) |\n|---|---|---|---|---|---|---|"
        )
        for system, method in itertools.product(SYSTEMS, METHODS):
            g = per_seed[
                (per_seed.system == system)
                & (per_seed.method == method)
                & (per_seed.scenarios == name)
            ]
            if g.empty:
                continue
            rev, col = PAPER[name][(system, method)]
            parts.append(
                f"| {system.upper()} | {method.upper()} | {len(g)} | {_cell(g.reverse_rate)} | "
                f"{rev:g}% | {_cell(g.collision_rate)} | {col:g}% |"
            )
        parts.append("")
    parts.append("### Reward, safe-distance violations, falsification (mean ± std over seeds)\n")
    parts.append(
        "| System | Method | test reward | test violations/episode | random reward "
        "| random violations/episode | falsified runs | falsifier min robustness |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    for system, method in itertools.product(SYSTEMS, METHODS):
        g = per_seed[(per_seed.system == system) & (per_seed.method == method)]
        if g.empty:
            continue
        t, r = g[g.scenarios == "test"], g[g.scenarios == "random"]
        falsified = t.falsified_runs.sum()
        attempted = t.falsifier_runs.sum()
        parts.append(
            f"| {system.upper()} | {method.upper()} | {_cell(t.mean_reward, 1, '')} | "
            f"{_cell(t.mean_safe_distance_violations, 1, '')} | {_cell(r.mean_reward, 1, '')} | "
            f"{_cell(r.mean_safe_distance_violations, 1, '')} | "
            f"{falsified:g}/{attempted:g} | {t.falsifier_min_robustness.min():.3g} |"
        )
    parts.append("\n### Per seed\n")
    parts.append(
        "| run | set | collisions | reverse | mean reward | violations/episode | falsified |\n"
        "|---|---|---|---|---|---|---|"
    )
    for row in per_seed.itertuples():
        parts.append(
            f"| {row.system}_{row.method}/seed_{row.seed} | {row.scenarios} | "
            f"{100 * row.collision_rate:.4f}% | {100 * row.reverse_rate:.4f}% | "
            f"{row.mean_reward:.6f} | {row.mean_safe_distance_violations:.4f} | "
            f"{row.falsified_runs:g}/{row.falsifier_runs:g} |"
        )
    parts.append("\n### One-sided tests over seeds (exact Mann-Whitney U; Welch's t)\n")
    parts.append(
        "| System | set | quantity | hypothesis | means | MWU p | Welch p |\n"
        "|---|---|---|---|---|---|---|"
    )
    shown = significance[significance.quantity != "collision_rate"] if len(significance) else []
    for row in getattr(shown, "itertuples", list)():
        parts.append(
            f"| {row.system.upper()} | {row.scenarios} | {row.quantity} | {row.hypothesis} | "
            f"{row.mean_better:.4g} vs {row.mean_worse:.4g} | {row.mwu_exact_p:.3f} | "
            f"{row.welch_p:.3g} |"
        )
    if check is not None:
        parts.append("\n### Subset re-evaluation (repeated by tests/test_results_page.py)\n")
        parts.append(
            "| run | scenarios | collisions | reverse | mean reward | violations/episode |\n"
            "|---|---|---|---|---|---|"
        )
        for name in SETS:
            c = check[name]
            parts.append(
                f"| {check['run']} | first {check['n']} {name} | {c['collisions']} | "
                f"{c['reverses']} | {c['mean_reward']:.6f} | "
                f"{c['mean_safe_distance_violations']:.4f} |"
            )
    return "\n".join(parts) + "\n"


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
    parser.add_argument("stage", choices=("train", "falsify", "collect", "all"))
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs", type=int, default=3, help="falsifier runs per policy")
    parser.add_argument("--budget", type=int, default=1000, help="simulations per falsifier run")
    parser.add_argument("--sweep", type=Path, default=SWEEP, help="sweep folder (falsify, collect)")
    parser.add_argument("--results", type=Path, default=RESULTS, help="output of collect")
    args = parser.parse_args(argv)
    if args.stage in ("train", "all"):
        train(args.seeds, args.workers)
    if args.stage in ("falsify", "all"):
        falsify(args.sweep, args.runs, args.budget)
    if args.stage in ("collect", "all"):
        collect(args.sweep, args.results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
