"""Reports over run folders: each kind of run's tables, falsification results, learning curves.

:func:`write_report` renders from run folders, per kind of run (:class:`ReportKind`), its
tables and learning curves: cells are ``mean ± std`` over seeds (sample std, ``ddof=1``; 0 for
a single seed), curves show the seed median with a min-max band over seeds (never below a
rate's 0, unlike mean ± std); then the falsification table of every run.

Runs on a scenario env (``env: {id: ...}``) are this module's kind: reported by their env id, a
table of the spec's violation rate, robustness and return on their ``test`` draw
(``evaluation/test.json``) and learning curves of the same three (:data:`USER_CURVE_METRICS`).
A client's runs are the client's kind, named by :data:`frarl.registration.SYSTEM_REPORTS`
(car following: the paper's Tables II/III and Figs. 4/5, :mod:`frarl.car_following.report`).
"""

from __future__ import annotations

import dataclasses
import functools
import io
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from frarl.output_folder import FILE, Layout, staged_folder
from frarl.registration import SYSTEM_REPORTS, load_entry_point
from frarl.training.run_folder import (
    RUN_CONFIG_KEYS,
    RunFolder,
    read_json,
    read_text,
    refuse_links,
)
from mtlfalsify.atomic import atomic_write_text, write_with
from mtlfalsify.errors import ConfigError, did_you_mean

METHOD_ORDER = ("ppo", "rarl", "frarl")
#: What a report folder holds (``--force`` replaces only such a folder).
REPORT_LAYOUT: Layout = {r"report\.md": FILE, r"curves_\w+\.png": FILE}
#: The learning-curve panels of a user-env run (its ``curves.csv`` columns).
USER_CURVE_METRICS = {
    "mean_return": "episode return",
    "violation_rate": "spec violation rate",
    "mean_robustness": "mean robustness",
}
#: The columns of a user-env run's table (:func:`user_env_table`), from its evaluation JSON.
USER_COLUMNS = {
    "violation_rate": "spec violated",
    "mean_robustness": "mean robustness",
    "min_robustness": "min robustness",
    "mean_return": "mean return",
}


def steps_label(value: float, _position: Any = None) -> str:
    """A training-step tick: ``0``, ``250k``, ``1M``, ``1.5M``.

    >>> [steps_label(v) for v in (0, 250_000, 1_000_000, 1_500_000)]
    ['0', '250k', '1M', '1.5M']
    """
    if abs(value) >= 1e6:
        return f"{value / 1e6:g}M"
    return f"{value / 1e3:g}k" if value else "0"


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """What a report needs from one run folder.

    Attributes:
        root: The run folder.
        method: ``ppo``, ``rarl`` or ``frarl``.
        system: ``ba`` or ``acc``.
        seed: The run's seed.
        metrics: Final evaluation metrics per scenario set (``evaluation/<set>.json``).
        curves: The learning curves (``curves.csv``), possibly empty.
        falsification: ``falsification/summary.json`` of ``frarl falsify``, or None.
        warmup_steps: t_f of the run (marked on the curves of adversarial methods).
        user_env: The run trained on a user's env; ``system`` is then its ``env.id``.
        kind: How the report shows it (:class:`ReportKind`).
    """

    root: Path
    method: str
    system: str
    seed: int
    metrics: dict[str, dict[str, Any]]
    curves: pd.DataFrame
    falsification: dict[str, Any] | None
    warmup_steps: int = 0
    user_env: bool = False
    kind: ReportKind = dataclasses.field(default_factory=lambda: ReportKind())


class ReportKind:
    """How a report shows the runs of one kind of World: a scenario env's (``env.id``) here.

    A client's kind subclasses it (:data:`frarl.registration.SYSTEM_REPORTS`).

    Attributes:
        sets: The evaluation sets read (``evaluation/<set>.json``) and plotted.
        required_metrics: The numbers every such file must hold.
        curve_panels: Learning-curve panels: curve key -> axis label.
        order: The systems first in the report, in this order (others sorted after).
    """

    sets: tuple[str, ...] = ("test",)
    required_metrics: tuple[str, ...] = ("violation_rate",)
    curve_panels: dict[str, str] = USER_CURVE_METRICS
    order: tuple[str, ...] = ()

    def label(self, system: str) -> str:
        """The system in the falsification table: the env id."""
        return system

    def curve_values(self, curves: pd.DataFrame, key: str) -> pd.Series | None:
        """A learning-curve column (None if absent, as in an older ``curves.csv``)."""
        return curves[key] if key in curves.columns else None

    def curve_title(self, system: str, scenarios: str) -> str:
        """The learning-curve figure's title."""
        return f"{system}: learning curves on the seeded draws of its search space"

    def sections(self, runs: Sequence[RunSummary]) -> list[str]:
        """The report's Markdown parts for ``runs`` (all of this kind)."""
        return [
            "\n## Runs on user environments (test: seeded draws of their space)\n",
            user_env_table(runs),
        ]


def kind_of_system(system: str, where: Path) -> ReportKind:
    """The report kind of a client's ``system`` (:data:`~frarl.registration.SYSTEM_REPORTS`).

    Raises:
        ConfigError: If no client reports ``system``, naming the config file.
    """
    if system not in SYSTEM_REPORTS:
        raise ConfigError(
            f"{where}: not a run's config: unknown system {system!r}"
            f"{did_you_mean(system, SYSTEM_REPORTS)}"
        )
    kind: ReportKind = load_entry_point(SYSTEM_REPORTS[system])
    return kind


#: What the falsification table reads from ``falsification/summary.json``, with its types.
REQUIRED_SUMMARY = {
    "n_falsified": (int,),
    "n_runs": (int,),
    "min_robustness": (int, float),
    "simulations": (int,),
}


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _read_run_config(path: Path) -> dict[str, Any]:
    """The fields of a run's ``config.yaml`` a report needs, checked (YAML errors located).

    Read with ``yaml.safe_load`` rather than :func:`~frarl.training.config.load_config`, so a
    run from another machine (whose spec paths do not exist here) still reports.

    Raises:
        ConfigError: If the file is not a run's config, naming it (and the line of a YAML
            error, e.g. a ``!!python`` tag).
    """
    text = read_text(path, "a run's config")
    try:
        cfg = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: invalid YAML: {problem}") from None
    if not isinstance(cfg, dict):
        raise ConfigError(f"{path}: not a run's config: a mapping of keys is expected")
    missing = [key for key in RUN_CONFIG_KEYS if key not in cfg]
    if missing:
        raise ConfigError(
            f"{path}: not a run's resolved config (no {', '.join(missing)}; frarl writes every "
            "field): the file is damaged"
        )
    for section in ("ppo", "env", "rarl", "falsification", "evaluation", "checkpoint"):
        if section in cfg and not isinstance(cfg[section], dict):
            raise ConfigError(
                f"{path}: not a run's config: '{section}' is not a section (a mapping of keys); "
                "the file is damaged"
            )
    env = cfg["env"]
    checks = {
        "method": isinstance(cfg.get("method"), str),
        "system": isinstance(cfg.get("system"), str)  # None: on a scenario env, env.id
        or (cfg.get("system") is None and env.get("id") is not None),
        "seed": isinstance(cfg.get("seed"), int) and not isinstance(cfg.get("seed"), bool),
        "warmup_steps": _is_number(cfg.get("warmup_steps", 0)),
        "env.id": isinstance(env.get("id"), (str, type(None))),
    }
    for key, ok in checks.items():
        if not ok:
            raise ConfigError(f"{path}: not a run's config: '{key}' is missing or has a wrong type")
    return cfg


def _read_metrics(path: Path, required: Sequence[str]) -> dict[str, Any]:
    """A run's ``evaluation/<set>.json``: a JSON object with the ``required`` numbers.

    Raises:
        ConfigError: Naming the file and what is wrong with it.
    """
    metrics = read_json(path, "evaluation metrics")
    if not isinstance(metrics, dict):
        raise ConfigError(
            f"{path}: not evaluation metrics: a JSON object is expected, "
            f"got a {type(metrics).__name__}"
        )
    missing = [key for key in required if not _is_number(metrics.get(key))]
    if missing:
        raise ConfigError(
            f"{path}: not evaluation metrics: no number for {', '.join(missing)} "
            "(run `frarl evaluate RUN` again)"
        )
    return metrics


def _read_curves(path: Path) -> pd.DataFrame:
    """A run's ``curves.csv`` (empty if it has no rows yet), with numeric steps and metrics.

    Raises:
        ConfigError: If it is not CSV text, has no ``step`` or ``scenarios`` column, or a
            non-numeric step or metric, naming the file.
    """
    text = read_text(path, "learning curves")
    if not text.strip():
        return pd.DataFrame()
    try:
        curves = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"{path}: not learning curves: {first}") from None
    missing = [c for c in ("step", "scenarios") if c not in curves.columns]
    if missing:
        raise ConfigError(
            f"{path}: not learning curves: no {' or '.join(repr(c) for c in missing)} column"
        )
    for column in curves.columns.drop("scenarios"):
        try:
            curves[column] = pd.to_numeric(curves[column])
        except (ValueError, TypeError):
            raise ConfigError(
                f"{path}: not learning curves: column {column!r} has a value that is not a number"
            ) from None
    curves["scenarios"] = curves["scenarios"].astype(str)
    return curves


def _read_summary(path: Path) -> dict[str, Any]:
    """A run's ``falsification/summary.json`` with the fields the falsification table reads."""
    summary = read_json(path, "a falsification summary")
    if not isinstance(summary, dict):
        raise ConfigError(f"{path}: not a falsification summary: a JSON object is expected")
    for key, types in REQUIRED_SUMMARY.items():
        value = summary.get(key)
        if not isinstance(value, types) or isinstance(value, bool):
            raise ConfigError(
                f"{path}: not a falsification summary: '{key}' is missing or not a number"
            )
    return summary


def load_run(root: str | Path) -> RunSummary:
    """Read a run folder's config, final metrics, curves and falsification summary.

    Every file is checked for what the report reads from it, and the folder for links
    (:func:`~frarl.training.run_folder.refuse_links`: nothing is read through one).

    Raises:
        ConfigError: If ``root`` is not a run folder, holds a symbolic link, or one of its
            files is damaged (naming the file).
    """
    run = RunFolder(Path(root))
    refuse_links(run.root)
    if not run.config.is_file():
        raise ConfigError(f"{run.root}: not a frarl run folder (no config.yaml)")
    cfg = _read_run_config(run.config)
    env_id = (cfg.get("env") or {}).get("id")
    kind = ReportKind() if env_id is not None else kind_of_system(cfg["system"], run.config)
    metrics = {}
    for name in kind.sets:
        path = run.evaluation(name)
        if path.is_file():
            metrics[name] = _read_metrics(path, kind.required_metrics)
    curves = _read_curves(run.curves_csv) if run.curves_csv.is_file() else pd.DataFrame()
    summary = run.falsification_dir / "summary.json"
    falsification = _read_summary(summary) if summary.is_file() else None
    return RunSummary(
        run.root,
        cfg["method"],
        env_id or cfg["system"],
        int(cfg["seed"]),
        metrics,
        curves,
        falsification,
        int(cfg.get("warmup_steps", 0)),
        env_id is not None,
        kind,
    )


def find_runs(paths: Iterable[str | Path]) -> list[RunSummary]:
    """Load every run folder among ``paths`` and their sub-folders (a sweep folder works)."""
    roots: list[Path] = []
    for p in map(Path, paths):
        if (p / "config.yaml").is_file():
            roots.append(p)
        else:
            roots.extend(sorted(c.parent for c in p.glob("**/config.yaml")))
    if not roots:
        raise ConfigError(f"no run folders (with config.yaml) under {', '.join(map(str, paths))}")
    return [load_run(r) for r in roots]


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for fewer than two values)."""
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else 0.0


def aggregate(runs: Sequence[RunSummary], scenarios: str) -> pd.DataFrame:
    """Per (system, method): mean and std over seeds of every scalar final metric.

    Returns:
        A frame indexed by (system, method) with columns ``<metric>_mean``, ``<metric>_std``
        and ``n_seeds``; runs without metrics for ``scenarios`` are left out.
    """
    rows = []
    for r in runs:
        m = r.metrics.get(scenarios)
        if m is None:
            continue
        scalars = {k: v for k, v in m.items() if isinstance(v, (int, float)) and k != "n_episodes"}
        rows.append({"system": r.system, "method": r.method, "seed": r.seed, **scalars})
    if not rows:
        return pd.DataFrame()
    frame = pd.DataFrame(rows)
    out = []
    for (system, method), group in frame.groupby(["system", "method"], sort=False):
        row: dict[str, Any] = {"system": system, "method": method, "n_seeds": len(group)}
        for col in group.columns.difference(["system", "method", "seed"]):
            row[f"{col}_mean"], row[f"{col}_std"] = _mean_std(group[col].dropna().tolist())
        out.append(row)
    return pd.DataFrame(out).set_index(["system", "method"])


def _percent(mean: float, std: float, n: int) -> str:
    """Format a rate as a percentage cell, ``mean ± std`` when there are several seeds."""
    return f"{100 * mean:.3g}% ± {100 * std:.2g}%" if n > 1 else f"{100 * mean:.3g}%"


def _number(mean: float, std: float, n: int) -> str:
    """Format a plain number cell, ``mean ± std`` when there are several seeds."""
    return f"{mean:.4g} ± {std:.2g}" if n > 1 else f"{mean:.4g}"


def _ordered(values: Iterable[str], order: Sequence[str]) -> list[str]:
    """Known names in the paper's order, unknown ones after them."""
    values = set(values)
    return [v for v in order if v in values] + sorted(values - set(order))


def user_env_table(runs: Sequence[RunSummary]) -> str:
    """Markdown table of user-env runs on their ``test`` draw: violations, robustness, return."""
    agg = aggregate([r for r in runs if r.user_env], "test")
    if agg.empty:
        return "_no evaluation of the runs on user environments (run `frarl evaluate RUN`)_\n"
    present = [c for c in USER_COLUMNS if f"{c}_mean" in agg.columns]
    lines = [
        "| Env | Method | seeds | " + " | ".join(USER_COLUMNS[c] for c in present) + " |",
        "|---" * (3 + len(present)) + "|",
    ]
    for system in sorted(agg.index.get_level_values(0).unique()):
        for method in _ordered(agg.loc[system].index, METHOD_ORDER):
            row = agg.loc[(system, method)]
            n = int(row["n_seeds"])
            cells = [system, method.upper(), str(n)]
            for c in present:
                fmt = _percent if c.endswith("_rate") else _number
                cells.append(fmt(row[f"{c}_mean"], row[f"{c}_std"], n))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def falsification_table(runs: Sequence[RunSummary]) -> str:
    """Markdown table of ``frarl falsify`` results: runs falsified and minimum robustness."""
    rows = [r for r in runs if r.falsification is not None]
    if not rows:
        return "_no falsification results (run `frarl falsify RUN`)_\n"
    lines = [
        "| System | Method | seed | falsifier runs falsified | min robustness | simulations |",
        "|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r.system, METHOD_ORDER.index(r.method), r.seed)):
        f = r.falsification
        assert f is not None
        lines.append(
            f"| {r.kind.label(r.system)} | {r.method.upper()} | {r.seed} | "
            f"{f['n_falsified']}/{f['n_runs']} | {f['min_robustness']:.4g} | "
            f"{f['simulations']} |"
        )
    return "\n".join(lines) + "\n"


def plot_learning_curves(runs: Sequence[RunSummary], system: str, scenarios: str) -> Any:
    """Learning curves of ``system``'s runs: one panel per curve of their kind's ``curve_panels``.

    Each method's line is the median over seeds, its band the min-max over seeds (car
    following: the paper's Figs. 4/5, reward, violations and failure rate vs steps).

    A dotted vertical line marks the warm-up t_f after which RARL's and FRARL's adversaries act.

    Seeds are aligned on the evaluation steps they share (linear interpolation onto the first
    seed's steps inside the common range), so runs of different length still average.

    Returns:
        A matplotlib Figure (Agg backend; never shown).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    kind = next(r.kind for r in runs if r.system == system)
    panels = kind.curve_panels
    fig, axes = plt.subplots(1, len(panels), figsize=(15, 3.8), constrained_layout=True)
    for method in _ordered({r.method for r in runs if r.system == system}, METHOD_ORDER):
        seeds = [
            r.curves[r.curves["scenarios"] == scenarios].sort_values("step")
            for r in runs
            if r.system == system and r.method == method and not r.curves.empty
        ]
        seeds = [c for c in seeds if len(c)]
        if not seeds:
            continue
        end = min(c["step"].max() for c in seeds)
        steps = seeds[0]["step"].to_numpy(float)
        steps = steps[steps <= end]
        for ax, (key, label) in zip(axes, panels.items(), strict=True):
            columns = [kind.curve_values(c, key) for c in seeds]
            if any(column is None for column in columns):
                continue  # an older curves.csv without this column
            values = np.stack(
                [np.interp(steps, c["step"], y) for c, y in zip(seeds, columns, strict=True)]
            )
            (line,) = ax.plot(
                steps,
                np.median(values, axis=0),
                label=f"{method.upper()} ({len(seeds)} seed{'s' if len(seeds) > 1 else ''})",
            )
            ax.fill_between(
                steps, values.min(axis=0), values.max(axis=0), color=line.get_color(), alpha=0.2
            )
            ax.set_xlabel("training steps")
            ax.set_ylabel(label)
            ax.xaxis.set_major_locator(MaxNLocator(6))
            ax.xaxis.set_major_formatter(FuncFormatter(steps_label))
    warmups = {r.warmup_steps for r in runs if r.system == system and r.method != "ppo"}
    for ax in axes:
        for t_f in sorted(warmups):  # where the adversaries start (Algorithm 1's t_f)
            ax.axvline(t_f, color="grey", linestyle=":", linewidth=1)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.suptitle(kind.curve_title(system, scenarios))
    return fig


def _kinds(runs: Sequence[RunSummary]) -> list[ReportKind]:
    """The kinds of ``runs``, clients' first (in their systems' order), scenario envs' last."""
    kinds: list[ReportKind] = []
    for r in sorted(runs, key=lambda r: r.user_env):
        if not any(r.kind is k for k in kinds):
            kinds.append(r.kind)
    return kinds


def write_report(paths: Iterable[str | Path], out: str | Path, *, force: bool = False) -> Path:
    """Render ``report.md`` (tables) and learning-curve PNGs for the runs under ``paths``.

    The report folder is written whole or not at all (:func:`frarl.output_folder.staged_folder`,
    each file through :mod:`mtlfalsify.atomic`).

    Args:
        paths: Run folders, or folders holding runs (a sweep folder).
        out: The report folder.
        force: Replace an existing report folder (only if it holds nothing but a report).

    Returns:
        The path of the Markdown report.

    Raises:
        ConfigError: No runs, or ``out`` exists (without ``force``, or holding other files).
        WriteError: The folder cannot be written (full disk, read-only), with the path.
    """
    import matplotlib.pyplot as plt

    runs = find_runs(paths)
    out = Path(out)
    with staged_folder(out, force=force, ours=REPORT_LAYOUT) as staging:
        parts = [f"# FRARL report ({len(runs)} runs)\n"]
        kinds = _kinds(runs)
        for kind in kinds:
            parts += kind.sections([r for r in runs if r.kind is kind])
        parts.append("\n## Falsification of the final policies\n")
        parts.append(falsification_table(runs))
        parts.append("\n## Learning curves\n")
        order = [system for kind in kinds for system in kind.order]
        for system in _ordered({r.system for r in runs if not r.curves.empty}, order):
            kind = next(r.kind for r in runs if r.system == system)
            stem = re.sub(r"\W+", "_", system)  # an env id: frarl/Pendulum-v0
            for scenarios in kind.sets:
                fig = plot_learning_curves(runs, system, scenarios)
                name = f"curves_{stem}_{scenarios}.png"
                write_with(staging / name, functools.partial(fig.savefig, dpi=110))
                plt.close(fig)
                parts.append(f"![{system} {scenarios}]({name})\n")
        parts.append("\n## Runs\n")
        parts.extend(f"- `{r.root}`: {r.system} {r.method} seed {r.seed}\n" for r in runs)
        atomic_write_text(staging / "report.md", "\n".join(parts))
    return out / "report.md"
