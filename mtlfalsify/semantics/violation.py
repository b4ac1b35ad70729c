"""When a spec is first violated: the time a user reads off a failed check.

A spec's verdict is its Boolean semantics at the first sample t_0. Where the top-level operator
is ``G[a,b] psi`` -- every safety spec, e.g. the paper's eq. (9) ``G(!collision & !reverse)``
-- the verdict fails exactly when psi is false at some sample j with t_j - t_0 in [a, b], so
the first such t_j is when the violation happens ("the cars collide at t = 4.24 s"). For any
other top-level operator the verdict is a property of t_0 itself, and a violated spec is
violated at t_0. A satisfied spec has no violation time.

>>> from mtlfalsify.syntax import parse_formula
>>> from mtlfalsify.trace import Trace
>>> trace = Trace([0.0, 0.5, 1.0, 1.5], {"x": [3.0, 2.0, -1.0, 4.0]})
>>> first_violation_time(parse_formula("G (x > 0)"), trace)
1.0
>>> first_violation_time(parse_formula("F[0, 0.5] (x < 0)"), trace)
0.0
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.semantics._common import window_constants
from mtlfalsify.semantics.robustness import compile_formula
from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace


def first_violation_time(
    formula: ast.Formula, trace: Trace, *, until: str = "strict"
) -> float | NDArray[np.float64] | None:
    """The time at which ``formula``, checked at the first sample, is first violated.

    For ``formula = G[a,b] psi``: ``min {t_j : t_j - t_0 in [a, b] (tolerance 1e-9),
    psi false at j}``; otherwise ``t_0`` if the formula is false at t_0. None (NaN per trace
    for a batched trace, shape ``(B,)``) where the formula holds at t_0.
    """
    times = trace.times
    if isinstance(formula, ast.Always):
        body_holds = compile_formula(formula.child, until=until).satisfaction_signal(trace)
        c_lo, c_hi = window_constants(formula.interval)
        in_window = (times >= times[0] + c_lo) & (times <= times[0] + c_hi)
        violated = ~body_holds & in_window
    else:
        holds = compile_formula(formula, until=until).satisfaction_signal(trace)
        violated = np.zeros(holds.shape, dtype=bool)
        violated[..., 0] = ~holds[..., 0]
    first = np.argmax(violated, axis=-1)  # the first True (0 where there is none)
    ever = violated.any(axis=-1)
    if violated.ndim == 1:
        return float(times[first]) if ever else None
    return np.where(ever, times[first], np.nan)
