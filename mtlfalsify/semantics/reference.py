"""The definitional robustness engine: the textbook recursion, slow on purpose.

This module is the oracle of the differential tests and the baseline of the benchmarks. It
transcribes the definitions of issue 2 (the paper's eq. (4)) with Python loops over samples
and windows, so that each line can be checked against the definition by reading it. Never use
it on long traces: bounded until costs O(n w^2).

For samples at times ``t_0 < ... < t_{n-1}`` and the robustness ``rho(phi, i)``:

* ``G[a,b] phi`` at i: ``min`` of ``rho(phi, j)`` over the future window of i (see
  :func:`future_window`); empty window: ``+inf``. ``F``: ``max``; empty: ``-inf``.
* ``phi U[a,b] psi`` at i: ``max`` over j in the window of
  ``min(rho(psi, j), min_k rho(phi, k))`` where k ranges over the samples strictly between i
  and j (``until="strict"``), over ``[i, j)`` (``"non-strict"``) or over ``[i, j]``
  (``"inclusive"``). The empty min is ``+inf``, the empty max ``-inf``.
* ``H``, ``O``, ``S`` mirror ``G``, ``F``, ``U`` backwards in time over the past window.

The Boolean semantics evaluates the same recursion on predicates coded +1 (holds) / -1 (fails);
a sample satisfies the formula iff the result is positive.

>>> from mtlfalsify.syntax import ast
>>> from mtlfalsify.trace import Trace
>>> x_pos = ast.Predicate(">", ast.Signal("x"), ast.Num(0.0))
>>> robustness_signal(ast.Always(x_pos, ast.Interval(0.0, 1.0)), Trace([0, 1, 2], {"x": [3, 1, 2]}))
array([1., 1., 2.])
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.semantics import _common
from mtlfalsify.syntax import ast
from mtlfalsify.trace import Trace

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def robustness_signal(formula: ast.Formula, trace: Trace, *, until: str = "strict") -> FloatArray:
    """Return the robustness ``rho(formula, i)`` at every sample i, by the definition.

    Args:
        formula: A resolved formula.
        trace: The trace; a batched trace is evaluated trace by trace.
        until: The until/since variant, one of ``UNTIL_VARIANTS``.

    Returns:
        float64 array of shape ``(T,)``, or ``(B, T)`` for a batched trace.

    Raises:
        ConfigError: For an unknown ``until`` variant.
        TraceError: For a missing signal or a non-finite arithmetic value.
    """
    return _evaluate(formula, trace, until, truth=False)


def satisfaction_signal(formula: ast.Formula, trace: Trace, *, until: str = "strict") -> BoolArray:
    """Return the Boolean semantics (does the formula hold at sample i?) at every sample.

    Same arguments and shapes as :func:`robustness_signal`; the result is a bool array.
    """
    return _evaluate(formula, trace, until, truth=True) > 0.0


def _evaluate(formula: ast.Formula, trace: Trace, until: str, *, truth: bool) -> FloatArray:
    _common.check_until_variant(until)
    trace.require(ast.signals_of(formula))
    if trace.is_batched:
        assert trace.batch_size is not None
        return np.stack(
            [
                _Evaluator(trace.select(b), until, truth).signal(formula)
                for b in range(trace.batch_size)
            ]
        )
    return _Evaluator(trace, until, truth).signal(formula)


def future_window(times: list[float], i: int, interval: ast.Interval) -> list[int]:
    """Samples j >= i with ``t_i + (a - tol) <= t_j <= t_i + (b + tol)``, in time order."""
    c_lo, c_hi = _common.window_constants(interval)
    return [j for j in range(i, len(times)) if times[i] + c_lo <= times[j] <= times[i] + c_hi]


def past_window(times: list[float], i: int, interval: ast.Interval) -> list[int]:
    """Samples j <= i with ``t_i - (b + tol) <= t_j <= t_i - (a - tol)``, nearest first."""
    c_lo, c_hi = _common.window_constants(interval)
    return [j for j in range(i, -1, -1) if times[i] - c_hi <= times[j] <= times[i] - c_lo]


def between_samples(i: int, j: int, past: bool, until: str) -> range:
    """The samples k at which phi must hold when sample j witnesses ``phi U psi`` at i.

    ``strict``: strictly between i and j; ``non-strict``: from i (included) to j (excluded);
    ``inclusive``: from i to j, both included. For since (``past``), j <= i and the ranges
    mirror (non-strict: from j excluded to i included).
    """
    step = -1 if past else 1
    if until == "strict":
        return range(i + step, j, step)
    if until == "non-strict":
        return range(i, j, step)
    return range(i, j + step, step)


class _Evaluator:
    """The recursion over one unbatched trace; ``truth`` selects the +-1 Boolean coding."""

    def __init__(self, trace: Trace, until: str, truth: bool) -> None:
        self.trace = trace
        self.times = [float(t) for t in trace.times]
        self.until = until
        self.truth = truth

    def signal(self, node: ast.Formula) -> FloatArray:
        return np.array(self.values(node), dtype=np.float64)

    def values(self, node: ast.Formula) -> list[float]:
        n = len(self.times)
        if isinstance(node, ast.Const):
            return [math.inf if node.value else -math.inf] * n
        if isinstance(node, ast.Predicate):
            left = self._expr(node.left)
            right = self._expr(node.right)
            fn = _common.predicate_truth if self.truth else _common.predicate_robustness
            return _as_list(fn(node.op, left, right), n)
        if isinstance(node, ast.InSet):
            points = _common.stack_points([self._expr(a) for a in node.args], (n,))
            fn_set = _common.set_truth if self.truth else _common.set_robustness
            return _as_list(fn_set(node, points), n)
        if isinstance(node, ast.Not):
            return [-v for v in self.values(node.child)]
        if isinstance(node, (ast.And, ast.Or, ast.Implies, ast.Iff)):
            left_v, right_v = self.values(node.left), self.values(node.right)
            return [_connective(node, lv, rv) for lv, rv in zip(left_v, right_v, strict=True)]
        if isinstance(node, ast.WINDOW_OPERATORS):
            child = self.values(node.child)
            past = isinstance(node, (ast.Historically, ast.Once))
            take_min = isinstance(node, (ast.Always, ast.Historically))
            window = past_window if past else future_window
            out = []
            for i in range(n):
                vals = [child[j] for j in window(self.times, i, node.interval)]
                if take_min:
                    out.append(min(vals, default=math.inf))
                else:
                    out.append(max(vals, default=-math.inf))
            return out
        if isinstance(node, ast.UNTIL_OPERATORS):
            return self._until(node)
        if isinstance(node, (ast.Prev, ast.Next, ast.Rise, ast.Fall)):
            return _sample_operator(node, self.values(node.child))
        raise TypeError(f"not a resolved formula node: {node!r}")

    def _until(self, node: ast.Until | ast.Since) -> list[float]:
        phi, psi = self.values(node.left), self.values(node.right)
        past = isinstance(node, ast.Since)
        window = past_window if past else future_window
        out = []
        for i in range(len(self.times)):
            best = -math.inf
            for j in window(self.times, i, node.interval):
                between = [phi[k] for k in between_samples(i, j, past, self.until)]
                best = max(best, min(psi[j], min(between, default=math.inf)))
            out.append(best)
        return out

    def _expr(self, expr: ast.Expr) -> FloatArray | float:
        return _common.evaluate_expr(expr, self.trace, self.trace.times)


def _sample_operator(node: ast.Formula, child: list[float]) -> list[float]:
    """``prev``, ``next``, ``rise``, ``fall`` from their definitions over sample indices.

    ``prev`` at sample i is the operand at i - 1, ``next`` the operand at i + 1; where that
    sample does not exist (the first, resp. last) the value is ``+inf`` (rtamt's weak
    ``prev``/``next``). ``rise``: ``min(rho_i, -rho_{i-1})``, ``fall``:
    ``min(-rho_i, rho_{i-1})``, with ``prev``'s ``+inf`` before the first sample.
    """
    n = len(child)
    if isinstance(node, ast.Next):
        return [math.inf if i == n - 1 else child[i + 1] for i in range(n)]
    if isinstance(node, ast.Prev):
        return [math.inf if i == 0 else child[i - 1] for i in range(n)]
    if isinstance(node, ast.Rise):  # phi now, and !phi at the previous sample
        return [min(child[i], math.inf if i == 0 else -child[i - 1]) for i in range(n)]
    # fall: !phi now, and phi at the previous sample
    return [min(-child[i], math.inf if i == 0 else child[i - 1]) for i in range(n)]


def _connective(node: ast.Formula, left: float, right: float) -> float:
    """``and``: min; ``or``: max; ``implies``: ``max(-l, r)``; ``iff``: both implications."""
    if isinstance(node, ast.And):
        return min(left, right)
    if isinstance(node, ast.Or):
        return max(left, right)
    if isinstance(node, ast.Implies):
        return max(-left, right)
    return min(max(-left, right), max(-right, left))


def _as_list(values: FloatArray | float, n: int) -> list[float]:
    return [float(v) for v in np.broadcast_to(np.asarray(values, dtype=np.float64), (n,))]
