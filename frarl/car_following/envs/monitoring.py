"""The shipped specs' robustness during an episode, from online monitors (issue 13).

:class:`EpisodeMonitor` feeds every step of ``rows`` independent episodes to online monitors
(:mod:`mtlfalsify.online`) of the specs of ``specs/frarl/<system>.mtl`` and keeps each spec's
*current robustness*: its robustness on the episode so far, over the samples whose verdict
is final. The shipped specs are all ``G phi`` (unbounded): the monitor streams ``H phi``,
whose latest final value is ``min_j phi_j`` over the samples j whose ``phi`` is final -- an
upper bound on the episode's robustness that can only decrease, and equal to it
(``spec.robustness(env.episode_trace())``, exactly) once the episode has ended and the
monitor was finished. Another spec shape reports its value once final (NaN before).

Rows restart independently (a finished env of a VecEnv starts a new episode while the others
go on), so each row has its own monitors: an online monitor's batch runs in lockstep. The
exception is the common shape ``G phi`` with a *state formula* phi (no temporal operator:
every shipped BA spec, ACC's safety and safe-distance specs): phi has no memory, so one
batched monitor of phi serves every row in lockstep (one call per step for all envs) and the
row's current robustness is the running minimum of its verdicts since the row's restart --
what the per-row monitor of ``H phi`` computes, the same floats.

The dense reward term of ``safe_distance_weight`` is ``w * (rho_t - rho_{t-1})`` for the
current robustness rho of ``safe_distance`` (``G (gap >= s_safe)``, eq. (12)): it sums over
an episode to ``w * (rho_end - rho_start)``, the safe-distance robustness of the episode
less that of its first sample, which the agent cannot change.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.online import OnlineMonitor
from mtlfalsify.resources import shipped_spec
from mtlfalsify.spec import load_all
from mtlfalsify.syntax import ast

FloatArray = NDArray[np.float64]

#: The spec whose current robustness the dense reward term uses.
DENSE_SPEC = "safe_distance"


@functools.lru_cache(maxsize=4)
def monitored_formulas(system: str) -> dict[str, tuple[ast.Formula, bool]]:
    """Per spec of ``specs/frarl/<system>.mtl``: the formula streamed, and whether it is H phi."""
    formulas = {}
    for name, spec in load_all(shipped_spec(f"frarl/{system}.mtl")).items():
        formula = spec.formula
        if isinstance(formula, ast.Always) and math.isinf(formula.interval.hi):
            formulas[name] = (ast.Historically(formula.child, formula.interval), True)
        else:
            formulas[name] = (formula, False)
    return formulas


class EpisodeMonitor:
    """Current robustness of every shipped spec of ``system`` for ``rows`` episodes.

    Args:
        system: ``"ba"`` or ``"acc"``.
        rows: Number of independent episodes (envs).
        dt: The sampling step (s): sample k of an episode is at time ``k * dt``.
        specs: Monitor only these specs of the file (default: every one); the dense reward
            alone needs only :data:`DENSE_SPEC`, and each spec costs a monitor per row.
    """

    def __init__(
        self, system: str, rows: int, dt: float, specs: tuple[str, ...] | None = None
    ) -> None:
        formulas = monitored_formulas(system)
        chosen = formulas if specs is None else {name: formulas[name] for name in specs}
        self.names = tuple(chosen)
        # G phi with a state formula phi: one lockstep monitor of phi for all rows
        self._lockstep = {
            name: OnlineMonitor(formula.child, batch=rows, until="strict", name=name)
            for name, (formula, running) in chosen.items()
            if running and is_state_formula(formula.child)
        }
        self._lockstep_calls = 0  # a state formula's verdicts do not depend on the times
        self._formulas = {k: v for k, v in chosen.items() if k not in self._lockstep}
        self.rows = rows
        self.dt = dt
        self.current = {name: np.full(rows, np.nan) for name in self.names}
        self._steps = np.zeros(rows, dtype=np.int64)
        self._monitors: list[dict[str, OnlineMonitor]] = [{} for _ in range(rows)]
        self.restart(np.arange(rows))

    def restart(self, rows: NDArray[np.int64]) -> None:
        """Start new episodes in ``rows`` (their next update is sample 0)."""
        for row in np.asarray(rows).tolist():
            self._monitors[row] = {
                name: OnlineMonitor(formula, until="strict", name=name)
                for name, (formula, _) in self._formulas.items()
            }
            self._steps[row] = 0
            for values in self.current.values():
                values[row] = np.nan

    def update(self, signals: dict[str, FloatArray], rows: NDArray[np.int64] | None = None) -> None:
        """Feed the current sample of every row, or of ``rows`` (signals: name -> ``(rows,)``)."""
        picked = slice(None) if rows is None else np.asarray(rows)
        if self._lockstep:
            time = float(self._lockstep_calls) * self.dt
            self._lockstep_calls += 1
            for name, monitor in self._lockstep.items():
                rho = monitor.update(time, **_read(monitor, signals)).robustness[:, 0][picked]
                running = self.current[name]
                seen = running[picked]
                running[picked] = np.where(np.isnan(seen), rho, np.minimum(seen, rho))
        if not self._formulas:
            self._steps[picked] += 1
            return
        for row in range(self.rows) if rows is None else np.asarray(rows).tolist():
            sample = {name: float(values[row]) for name, values in signals.items()}
            time = float(self._steps[row]) * self.dt
            for name, monitor in self._monitors[row].items():
                self._take(name, row, monitor.update(time, **_read(monitor, sample)))
            self._steps[row] += 1

    def finish(self, rows: NDArray[np.int64]) -> None:
        """End the episodes of ``rows``: every verdict becomes final."""
        for row in np.asarray(rows).tolist():
            for name, monitor in self._monitors[row].items():
                self._take(name, row, monitor.finish())

    def dense_term(self, before: FloatArray, weight: float) -> FloatArray:
        """``weight * (rho - before)`` of :data:`DENSE_SPEC` per row (0 where not finite)."""
        if weight == 0.0 or DENSE_SPEC not in self.current:
            return np.zeros(self.rows)
        change = self.current[DENSE_SPEC] - before
        return np.where(np.isfinite(change), weight * change, 0.0)

    def dense_value(self) -> FloatArray:
        """The current robustness of :data:`DENSE_SPEC` per row (a copy; NaN if absent)."""
        values = self.current.get(DENSE_SPEC)
        return np.full(self.rows, np.nan) if values is None else values.copy()

    def values(self, row: int) -> dict[str, float]:
        """The current robustness of every spec in ``row`` (NaN while none is final)."""
        return {name: float(values[row]) for name, values in self.current.items()}

    def _take(self, name: str, row: int, verdicts) -> None:
        if not len(verdicts):
            return
        running = self._formulas[name][1]
        if running:  # H phi: its latest final value
            self.current[name][row] = float(verdicts.robustness[-1])
        elif verdicts.times[0] == 0.0:  # the value at the first sample
            self.current[name][row] = float(verdicts.robustness[0])


def is_state_formula(formula: ast.Formula | ast.Expr) -> bool:
    """Whether ``formula`` has no temporal operator (its value at a sample is that sample's).

    One bottom-up pass of :func:`mtlfalsify.syntax.ast.fold` (a shared ``let`` is visited once).
    """
    # rise/fall/prev/next read the previous or next sample: temporal too
    temporal = ast.TEMPORAL_OPERATORS

    def combine(node: ast.Formula | ast.Expr, below: list[bool]) -> bool:
        return not isinstance(node, temporal) and all(below)

    return ast.fold(formula, ast.children, combine)


def _read(monitor: OnlineMonitor, sample: dict[str, Any]) -> dict[str, Any]:
    return {name: sample[name] for name in monitor.signals}
