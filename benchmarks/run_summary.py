"""The ARCH-COMP summary of seeded falsification runs, shared by the falsification benchmarks.

ARCH's convention: a row is ``runs`` independent runs of one falsifier on one spec; its rate is
the number of falsified runs, its mean and median the simulations of the successful runs only,
each counted up to the first falsifying candidate (the corner phase included).
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from mtlfalsify.falsify.base import FalsificationResult


def summarise_runs(results: Sequence[FalsificationResult]) -> dict[str, Any]:
    """Rate, mean / median simulations to falsification, robustness and cost of the runs.

    ``ms_per_simulation`` splits the wall time of every simulation (falsifying or not) into
    the simulator, the monitor and the falsifier's own bookkeeping.
    """
    hits = [r.simulations_to_falsification for r in results if r.falsified]
    simulations = sum(r.simulations for r in results)
    return {
        "runs": len(results),
        "falsified": len(hits),
        "mean_simulations": statistics.fmean(hits) if hits else None,
        "median_simulations": statistics.median(hits) if hits else None,
        "simulations_per_run": [r.simulations_to_falsification or r.simulations for r in results],
        "corners": results[0].corners,
        "min_robustness": min(r.robustness for r in results),
        "robustness_per_run": [r.robustness for r in results],
        "ms_per_simulation": {
            "simulator": 1e3 * sum(r.simulation_time for r in results) / simulations,
            "monitor": 1e3 * sum(r.robustness_time for r in results) / simulations,
            "falsifier": 1e3 * sum(r.falsifier_time for r in results) / simulations,
        },
        "wall_time_s": sum(r.wall_time for r in results),
    }


def stats_columns(row: dict[str, Any], digits: int = 3) -> str:
    """A summarised row's printed columns: rate, mean, median, best robustness, sim/mon ms."""

    def fmt(value: float | None) -> str:
        return "-" if value is None else f"{value:.1f}"

    ms = row["ms_per_simulation"]
    return (
        f"{row['falsified']:>2}/{row['runs']:<2} "
        f"{fmt(row['mean_simulations']):>7} {fmt(row['median_simulations']):>7} "
        f"{min(row['robustness_per_run']):>10.{digits}f} "
        f"{ms['simulator']:>7.2f} {ms['monitor']:>7.2f}"
    )
