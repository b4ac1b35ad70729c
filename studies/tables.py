"""The study's tables and statistics: per-seed rows, aggregates, tests, Markdown.

Pure functions of the committed run folders (``results/study/runs/``), used by
:mod:`studies.study` (``collect``) and by ``tests/test_results_page.py``.
"""

from __future__ import annotations

import itertools
import json
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mtlfalsify.atomic import atomic_write_text

SETS = ("test", "random")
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
#: The tested quantities the page shows (all of TESTED go to significance.csv).
PAGE_TESTS = ("failure_rate", "reward_loss", "mean_safe_distance_violations", "violation_depth")
#: Per-seed quantities tested for the ordering (lower is better for all of them);
#: violation_depth = -(full-budget min robustness) is a property of the policy alone, so it
#: is tested once, with the test-set rows; reward_loss = -mean_reward.
TESTED = (
    "failure_rate",
    "reward_loss",
    "collision_rate",
    "reverse_rate",
    "mean_safe_distance_violations",
    "violation_depth",
)


def run_folders(root: Path) -> list[Path]:
    """Every finished ``<system>_<label>/seed_<k>`` run folder under ``root``, sorted.

    Finished = it has its final ``model.zip``: a run still training (or stopped early) has
    only checkpoints, and a study over it would measure a checkpoint as the final policy.
    """
    return sorted(p.parent for p in root.glob("*_*/seed_*/model.zip"))


def run_key(run: Path) -> tuple[str, str, int]:
    """``(system, label, seed)`` of a ``<system>_<label>/seed_<k>`` run folder."""
    system, label = run.parent.name.split("_", 1)
    return system, label, int(run.name.split("_")[1])


def final_policy_rollouts(
    run: Path, sets: Sequence[str], n: int | None
) -> Iterator[tuple[Any, str, int, Any]]:
    """For each of ``sets``: the recorded rollout of ``run``'s final deterministic policy.

    Each set is the fixed subset of ``n`` scenarios (all where None) drawn with the run's
    evaluation seed, rolled out as ``evaluate`` does (the same initial gaps) in the world the
    run trained in. Yields ``(cfg, set name, scenarios, RolloutResult)``; the policy loads
    once. (One recorded rollout is ~33 kB a scenario: ~1 GB at 28,037.)
    """
    from frarl.car_following.envs.rollout import rollout  # (frarl: only for studies of runs)
    from frarl.car_following.training.data import fixed_subset, scenario_set
    from frarl.car_following.training.envs import world_params
    from frarl.policy import deterministic_policy
    from frarl.training.post import load_run_policy

    cfg, model = load_run_policy(run)
    policy = deterministic_policy(model)
    params = world_params(cfg.env)
    system = run_key(run)[0]
    for name in sets:
        chosen = fixed_subset(scenario_set(cfg.env, name), n, cfg.evaluation.seed)
        yield cfg, name, len(chosen), rollout(system, policy, chosen, record=True, params=params)


def write_run_study(
    out: Path,
    runs: list[Path],
    measure: Callable[[Path], list[dict]],
    markdown: Callable[[pd.DataFrame], str],
) -> pd.DataFrame:
    """Measure each run, write ``out/per_run.csv`` and ``out/tables.md``, print the tables.

    ``measure(run)`` gives a run's rows (progress on stderr); ``markdown`` makes the tables of
    all rows. Both files are written atomically. Returns the rows.
    """
    rows = []
    for i, run in enumerate(runs, 1):
        rows.extend(measure(run))
        print(f"[{i}/{len(runs)}] {run}", file=sys.stderr, flush=True)
    per_run = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "per_run.csv", per_run.to_csv(index=False), overwrite=True)
    atomic_write_text(out / "tables.md", markdown(per_run), overwrite=True)
    print(markdown(per_run))
    return per_run


def select_runs(roots: list[Path], labels: str, systems: set[str]) -> list[Path]:
    """The finished run folders under ``roots`` of ``systems`` and ``labels``.

    ``labels`` is comma-separated (empty: every label).
    """
    wanted = {label for label in labels.split(",") if label}
    return [
        run
        for root in roots
        for run in run_folders(root)
        if run_key(run)[0] in systems and (not wanted or run_key(run)[1] in wanted)
    ]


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
        depth_file = run / "falsification" / "depth.json"
        depth = json.loads(depth_file.read_text(encoding="utf-8")) if depth_file.is_file() else {}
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
                    "reward_loss": -m["mean_reward"],
                    "mean_safe_distance_violations": m["mean_safe_distance_violations"],
                    "safety_min_robustness": m["robustness"]["safety"]["min"],
                    "falsifier_runs": fals.get("n_runs"),
                    "falsified_runs": fals.get("n_falsified"),
                    "falsifier_first_robustness": fals.get("min_robustness"),
                    "falsifier_simulations": fals.get("simulations"),
                    "deepest_robustness": depth.get("min_robustness"),
                    "violation_depth": -depth["min_robustness"] if depth else None,
                }
            )
    frame = pd.DataFrame(rows)
    order = (  # the paper's order: BA before ACC, PPO, RARL, FRARL, then seeds, test first
        frame.system.map(SYSTEMS.index),
        frame.method.map(METHODS.index),
        frame.seed,
        frame.scenarios.map(SETS.index),
    )
    keys = pd.DataFrame(dict(enumerate(order)))
    return frame.loc[keys.sort_values(list(keys.columns)).index].reset_index(drop=True)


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

    ``scipy.stats.mannwhitneyu(x, y, alternative="less")`` with a permutation null that
    enumerates all C(n+m, n) relabellings of the pooled sample (``n_resamples=inf``): exact
    under H0 (exchangeable labels) and valid with ties, unlike scipy's ``method="exact"`` (which
    assumes none) and the normal approximation. NaN when a sample has fewer than two values
    (scipy's permutation test needs two per sample; one seed is no test).
    """
    from scipy import stats

    if min(len(x), len(y)) < 2:
        return float("nan")
    exact = stats.PermutationMethod(n_resamples=np.inf)
    return float(stats.mannwhitneyu(x, y, alternative="less", method=exact).pvalue)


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
            if quantity == "violation_depth" and name != "test":
                continue
            for better, worse in (("frarl", "ppo"), ("frarl", "rarl"), ("rarl", "ppo")):
                x = group.loc[group["method"] == better, quantity].dropna().to_numpy(float)
                y = group.loc[group["method"] == worse, quantity].dropna().to_numpy(float)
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


def _cell(values: pd.Series, scale: float = 100.0, unit: str = "%") -> str:
    """``mean ± std`` over seeds (std with ddof=1), scaled (percent by default)."""
    mean, std = scale * values.mean(), scale * values.std(ddof=1)
    return f"{mean:.3g}{unit} ± {std:.2g}{unit}" if len(values) > 1 else f"{mean:.3g}{unit}"


def significance_markdown(significance: pd.DataFrame) -> str:
    """The page's view of :func:`significance_table`: FRARL against PPO and RARL.

    One row per system, scenario set and quantity (collision and reverse rates are tested in
    ``significance.csv``; the page shows their sum, the failure rate).
    """
    lines = [
        "\n### One-sided tests over seeds: is FRARL lower? (exact Mann-Whitney U; Welch's t)\n",
        "| System | set | quantity (lower is better) | FRARL | PPO | RARL "
        "| p MWU vs PPO | p MWU vs RARL | p Welch vs PPO | p Welch vs RARL |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    if significance.empty:
        return "\n".join(lines) + "\n"
    shown = significance[significance.quantity.isin(PAGE_TESTS)]
    for (system, name, quantity), g in shown.groupby(
        ["system", "scenarios", "quantity"], sort=False
    ):
        by = {row.hypothesis: row for row in g.itertuples()}
        vs_ppo, vs_rarl = by.get("frarl < ppo"), by.get("frarl < rarl")
        if vs_ppo is None or vs_rarl is None:
            continue
        lines.append(
            f"| {system.upper()} | {name} | {quantity} | {vs_ppo.mean_better:.4g} | "
            f"{vs_ppo.mean_worse:.4g} | {vs_rarl.mean_worse:.4g} | {vs_ppo.mwu_exact_p:.3f} | "
            f"{vs_rarl.mwu_exact_p:.3f} | {vs_ppo.welch_p:.2g} | {vs_rarl.welch_p:.2g} |"
        )
    return "\n".join(lines) + "\n"


def falsification_table(rows: pd.DataFrame) -> str:
    """Falsification of the final policies per system and method (one row per run in ``rows``).

    Columns: falsifier runs (stopping at the first counterexample) that broke the policy, the
    mean simulations they needed per policy, and the full-budget minimum robustness of the
    safety spec (mean ± std over seeds, and the worst seed).
    """
    lines = [
        "\n### Falsification of the final policies (cross-entropy, safety spec eq. (9))\n",
        "| System | Method | policies broken | falsifier runs that found a violation "
        "| simulations to the first violations (per policy) | full-budget min robustness "
        "| worst |\n|---|---|---|---|---|---|---|",
    ]
    for system, method in itertools.product(SYSTEMS, METHODS):
        g = rows[(rows.system == system) & (rows.method == method)].dropna(
            subset=["falsified_runs", "deepest_robustness"]
        )
        if g.empty:
            continue
        broken = int((g.deepest_robustness < 0).sum())
        lines.append(
            f"| {system.upper()} | {method.upper()} | {broken}/{len(g)} | "
            f"{g.falsified_runs.sum():g}/{g.falsifier_runs.sum():g} | "
            f"{g.falsifier_simulations.mean():.0f} | {_cell(g.deepest_robustness, 1, '')} | "
            f"{g.deepest_robustness.min():.3g} |"
        )
    return "\n".join(lines) + "\n"


def markdown_tables(per_seed: pd.DataFrame, significance: pd.DataFrame, check: dict | None) -> str:
    """The page's tables: rates beside the paper's, other metrics, falsification, tests.

    ``check`` (from :func:`studies.study.subset_check`) adds the subset table that the page
    test repeats.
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
    parts.append("### Reward and safe-distance violations (mean ± std over seeds)\n")
    parts.append(
        "| System | Method | test reward | test violations/episode | random reward "
        "| random violations/episode |\n|---|---|---|---|---|---|"
    )
    for system, method in itertools.product(SYSTEMS, METHODS):
        g = per_seed[(per_seed.system == system) & (per_seed.method == method)]
        if g.empty:
            continue
        t, r = g[g.scenarios == "test"], g[g.scenarios == "random"]
        parts.append(
            f"| {system.upper()} | {method.upper()} | {_cell(t.mean_reward, 1, '')} | "
            f"{_cell(t.mean_safe_distance_violations, 1, '')} | {_cell(r.mean_reward, 1, '')} | "
            f"{_cell(r.mean_safe_distance_violations, 1, '')} |"
        )
    parts.append(falsification_table(per_seed[per_seed.scenarios == "test"]))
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
    parts.append(significance_markdown(significance))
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


def ablation_table(per_seed: pd.DataFrame, ablation: pd.DataFrame) -> str:
    """FRARL on ACC, mixing ratio 1.0 (the study) vs 0.5 (the ablation), on the same seeds."""
    seeds = sorted(set(ablation.seed))
    base = per_seed[
        (per_seed.system == "acc") & (per_seed.method == "frarl") & per_seed.seed.isin(seeds)
    ]
    lines = [
        "| mixing ratio | seeds | set | collision | reverse | mean reward | violations/episode "
        "| falsified runs | full-budget min robustness |\n|---|---|---|---|---|---|---|---|---|",
    ]
    for ratio, frame in (("1.0 (study)", base), ("0.5 (ablation)", ablation)):
        for name in SETS:
            g = frame[frame.scenarios == name]
            if g.empty:
                continue
            lines.append(
                f"| {ratio} | {', '.join(map(str, sorted(g.seed)))} | {name} | "
                f"{_cell(g.collision_rate)} | {_cell(g.reverse_rate)} | "
                f"{_cell(g.mean_reward, 1, '')} | {_cell(g.mean_safe_distance_violations, 1, '')} "
                f"| {g.falsified_runs.sum():g}/{g.falsifier_runs.sum():g} | "
                f"{', '.join(f'{v:.3g}' for v in g.deepest_robustness)} |"
            )
    return "\n".join(lines) + "\n"
