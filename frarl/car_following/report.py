"""How ``frarl report`` shows car-following runs: the paper's Tables II/III and Figs. 4/5.

The paper reports, per system (BA, ACC) and method (PPO, RARL, FRARL), the average rate of
reverse driving and collisions over the test scenarios (Table II: HighD, Table III: random), and
learning curves of episode reward and safe-distance violations versus training steps with the
spread over 10 seeds (Figs. 4, 5). :data:`REPORT` (a :class:`frarl.reporting.ReportKind`,
named for both systems by :data:`frarl.registration.SYSTEM_REPORTS`) renders the same: the
two tables and a table of reward, safe-distance violations and robustness per set, and
learning curves with a third panel for the failure rate (collision + reverse, the tables'
headline numbers).
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from frarl.reporting import (
    METHOD_ORDER,
    ReportKind,
    RunSummary,
    _number,
    _ordered,
    _percent,
    aggregate,
)

SYSTEM_ORDER = ("ba", "acc")
SCENARIO_TITLES = {"test": "test-split", "random": "random"}
CURVE_METRICS = {
    "mean_reward": "episode reward",
    "mean_safe_distance_violations": "safe-distance violations (steps)",
    "failure_rate": "collision + reverse rate (%)",
}
#: The metrics each table reads from a run's ``evaluation/<set>.json`` (numbers).
REQUIRED_METRICS = ("collision_rate", "reverse_rate")


def curve_values(curves: pd.DataFrame, key: str) -> pd.Series | None:
    """A learning-curve column (None if absent); ``failure_rate``: collision + reverse, in %."""
    if key == "failure_rate":
        if not {"collision_rate", "reverse_rate"} <= set(curves.columns):
            return None
        return 100 * (curves["collision_rate"] + curves["reverse_rate"])
    return curves[key] if key in curves.columns else None


def rate_table(runs: Sequence[RunSummary], scenarios: str) -> str:
    """Markdown table shaped like the paper's Tables II/III: reverse and collision rates.

    Rows are methods, column groups systems; each cell is the mean (± std) over seeds of the
    fraction of scenarios that ended in reverse driving / a collision.
    """
    agg = aggregate(runs, scenarios)
    if agg.empty:
        return f"_no evaluation on {scenarios} scenarios_\n"
    systems = _ordered(agg.index.get_level_values(0), SYSTEM_ORDER)
    methods = _ordered(agg.index.get_level_values(1), METHOD_ORDER)
    head = "| Violation | " + " | ".join(
        f"{s.upper()} Reverse | {s.upper()} Collision" for s in systems
    )
    lines = [head + " |", "|---" * (1 + 2 * len(systems)) + "|"]
    for method in methods:
        cells = [method.upper()]
        for system in systems:
            if (system, method) not in agg.index:
                cells += ["-", "-"]
                continue
            row = agg.loc[(system, method)]
            n = int(row["n_seeds"])
            for key in ("reverse_rate", "collision_rate"):
                cells.append(_percent(row[f"{key}_mean"], row[f"{key}_std"], n))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def metrics_table(runs: Sequence[RunSummary], scenarios: str) -> str:
    """Markdown table of reward, safe-distance violations and spec robustness per system/method."""
    agg = aggregate(runs, scenarios)
    if agg.empty:
        return f"_no evaluation on {scenarios} scenarios_\n"
    columns = {
        "mean_reward": "mean reward",
        "mean_safe_distance_violations": "safe-distance violations/episode",
        "min_robustness": "min robustness",
        "violated_rate": "spec violated",
    }
    present = [c for c in columns if f"{c}_mean" in agg.columns]
    lines = [
        "| System | Method | seeds | " + " | ".join(columns[c] for c in present) + " |",
        "|---" * (3 + len(present)) + "|",
    ]
    for system in _ordered(agg.index.get_level_values(0), SYSTEM_ORDER):
        for method in _ordered(agg.index.get_level_values(1), METHOD_ORDER):
            if (system, method) not in agg.index:
                continue
            row = agg.loc[(system, method)]
            n = int(row["n_seeds"])
            cells = [system.upper(), method.upper(), str(n)]
            for c in present:
                fmt = _percent if c.endswith("_rate") else _number
                cells.append(fmt(row[f"{c}_mean"], row[f"{c}_std"], n))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


class CarFollowingReport(ReportKind):
    """Tables II/III, the metrics tables and Figs. 4/5's panels for ``system: ba|acc`` runs."""

    sets = tuple(SCENARIO_TITLES)
    required_metrics = REQUIRED_METRICS
    curve_panels = CURVE_METRICS
    order = SYSTEM_ORDER

    def label(self, system: str) -> str:
        """``BA`` / ``ACC``."""
        return system.upper()

    def curve_values(self, curves: pd.DataFrame, key: str) -> pd.Series | None:
        """:func:`curve_values` (the failure rate from its two columns)."""
        return curve_values(curves, key)

    def curve_title(self, system: str, scenarios: str) -> str:
        """``BA: learning curves on test-split scenarios``."""
        return f"{system.upper()}: learning curves on {SCENARIO_TITLES[scenarios]} scenarios"

    def sections(self, runs: Sequence[RunSummary]) -> list[str]:
        """Per scenario set: the rate table (shaped like Table II / III), then the metrics."""
        parts = []
        for number, (scenarios, title) in zip(("II", "III"), SCENARIO_TITLES.items(), strict=True):
            parts.append(
                f"## Average rate of unsafe behaviours over {title} scenarios "
                f"(shaped like Table {number})\n"
            )
            parts.append(rate_table(runs, scenarios))
            parts.append(f"\n### Reward, safe-distance violations, robustness ({title})\n")
            parts.append(metrics_table(runs, scenarios))
        return parts


REPORT = CarFollowingReport()
