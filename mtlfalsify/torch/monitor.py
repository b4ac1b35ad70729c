"""The robustness monitor on torch tensors: batched, differentiable, CPU or CUDA.

:class:`TorchMonitor` evaluates a resolved formula on a :class:`TensorTrace` (signals as
tensors of shape ``(T,)`` or ``(B, T)``, time stamps as a numpy array) with the algorithms of
the numpy engine (:mod:`mtlfalsify.torch.kernels`). With ``gradient="exact"`` its float64
values equal :class:`mtlfalsify.semantics.robustness.Monitor`'s bit for bit:

* windows are selected by the numpy engine's own :func:`~mtlfalsify.semantics.windows.
  future_windows` (past operators on the reversed time stamps, as there);
* ``+ - * /``, ``abs``, ``min``, ``max`` and negation are correctly rounded in torch as in
  numpy; ``exp``, ``sqrt``, ``^`` and set distances are not computed identically by the two
  libraries (about 1% of ``exp`` values differ in the last ulp), so atoms that use them take
  their *value* from the shared numpy arithmetic (:mod:`mtlfalsify.semantics._common`) and
  their *gradient* from the torch expression (``value + (t - t.detach())``, which adds an
  exact zero). Polytope outside distances take the gradient of the most violated face.

Non-finite arithmetic raises the numpy engine's located :class:`~mtlfalsify.errors.TraceError`.

>>> import torch
>>> from mtlfalsify.syntax import ast
>>> formula = ast.Always(ast.Predicate(">", ast.Signal("x"), ast.Num(0.0)))
>>> x = torch.tensor([[3.0, 1.0, 2.0]], dtype=torch.float64, requires_grad=True)
>>> rho = TorchMonitor(formula).robustness(TensorTrace([0.0, 1.0, 2.0], {"x": x}))
>>> rho.backward(); rho.tolist(), x.grad.tolist()
([1.0], [[0.0, 1.0, 0.0]])
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import torch

from mtlfalsify.errors import TraceError
from mtlfalsify.semantics import _common
from mtlfalsify.semantics.plan import PlanNode, kernels_for, lower
from mtlfalsify.semantics.windows import Windows, future_windows
from mtlfalsify.syntax import ast
from mtlfalsify.torch import kernels
from mtlfalsify.torch.smooth import make_mode
from mtlfalsify.trace import Trace

Tensor = torch.Tensor
INF = math.inf

#: Operations whose float64 results numpy and torch do not round identically.
_INEXACT_CALLS = frozenset({"exp", "sqrt"})


class TensorTrace:
    """Named signals as tensors on shared time stamps (the torch counterpart of :class:`Trace`).

    Args:
        times: Strictly increasing time stamps ``(T,)`` (numpy or a list; never differentiated).
        signals: Name -> tensor of shape ``(T,)`` or ``(B, T)``, all on one device.
    """

    def __init__(self, times: object, signals: Mapping[str, Tensor]) -> None:
        self.times = np.ascontiguousarray(np.asarray(times, dtype=np.float64))
        self.signals = dict(signals)

    def __getitem__(self, name: str) -> Tensor:
        return self.signals[name]

    def __len__(self) -> int:
        return int(self.times.size)

    @classmethod
    def from_trace(cls, trace: Trace, *, device: str | torch.device = "cpu") -> TensorTrace:
        """A float64 tensor copy of a numpy :class:`Trace`."""
        return cls(
            trace.times,
            {n: torch.tensor(trace[n], dtype=torch.float64, device=device) for n in trace},
        )

    def to_trace(self) -> Trace:
        """The detached numpy :class:`Trace` of the same values."""
        return Trace(self.times, {n: v.detach().cpu().numpy() for n, v in self.signals.items()})


@dataclass
class Evaluation:
    """A robustness signal and the bound on its distance to the exact one.

    Attributes:
        signal: Robustness at every sample, ``(T,)`` or ``(B, T)``.
        error_bound: ``|signal - exact| <= error_bound`` everywhere (0 for ``exact``,
            ``tau * sum log n`` for ``logsumexp``; NaN for ``gmsr``, whose bound is relative).
    """

    signal: Tensor
    error_bound: float


@dataclass
class _Context:
    trace: TensorTrace
    shape: tuple[int, ...]
    dtype: torch.dtype
    device: torch.device
    expressions: dict[ast.Expr, Tensor | float] = field(default_factory=dict)
    windows: dict[tuple[float, float, bool], Windows] = field(default_factory=dict)
    numpy_trace: Trace | None = None

    def as_numpy(self) -> Trace:
        """The detached numpy copy of the trace (made once per evaluation)."""
        if self.numpy_trace is None:
            self.numpy_trace = self.trace.to_trace()
        return self.numpy_trace


class TorchMonitor:
    """A resolved formula evaluated on tensors (module docstring).

    Args:
        formula: A resolved formula.
        until: The until/since variant (``"strict"``, ``"non-strict"``, ``"inclusive"``).
        gradient: ``"exact"``, ``"logsumexp"`` or ``"gmsr"`` (:mod:`mtlfalsify.torch.smooth`).
        temperature: ``tau`` of ``logsumexp``.
        p: Exponent of ``gmsr``.

    Raises:
        ConfigError: Unknown until variant or gradient mode, bad temperature or exponent.
    """

    def __init__(
        self,
        formula: ast.Formula,
        *,
        until: str = "strict",
        gradient: str = "exact",
        temperature: float = 0.1,
        p: float = 4.0,
    ) -> None:
        self.formula = formula
        self.until = _common.check_until_variant(until)
        self.mode = make_mode(gradient, temperature, p)
        self.plan = lower(formula, self.until)
        self._program = kernels_for(self.plan, _KERNELS, "torch")
        self.signals: frozenset[str] = self.plan.signals

    def __repr__(self) -> str:
        return f"TorchMonitor({self.formula!r}, gradient={self.mode.name!r})"

    def evaluate(self, trace: TensorTrace | Trace) -> Evaluation:
        """Robustness at every sample and its error bound (see :class:`Evaluation`).

        Raises:
            TraceError: A missing signal, or a non-finite arithmetic value (located).
        """
        if isinstance(trace, Trace):
            trace = TensorTrace.from_trace(trace)
        missing = sorted(self.signals - set(trace.signals))
        if missing:
            raise TraceError(f"the trace has no signal {', '.join(map(repr, missing))}")
        tensors = list(trace.signals.values())
        if tensors:
            shape = tuple(torch.broadcast_shapes(*(t.shape for t in tensors)))
            dtype, device = tensors[0].dtype, tensors[0].device
        else:
            shape, dtype, device = (len(trace),), torch.float64, torch.device("cpu")
        ctx = _Context(trace, shape, dtype, device)
        results: list[tuple[Tensor | float, float]] = []  # (value, error bound) by plan node
        for node, kernel in self._program:
            results.append(kernel(self, node, [results[c] for c in node.children], ctx))
        value, bound = results[-1]
        return Evaluation(self._full(value, ctx).expand(shape), bound)

    def robustness_signal(self, trace: TensorTrace | Trace) -> Tensor:
        """Robustness at every sample, ``(T,)`` or ``(B, T)``."""
        return self.evaluate(trace).signal

    def robustness(self, trace: TensorTrace | Trace) -> Tensor:
        """Robustness at the first sample, ``rho(phi, y, 0)``: a scalar or ``(B,)``."""
        return self.robustness_signal(trace)[..., 0]

    # ------------------------------------------------------------------ evaluation

    @staticmethod
    def _full(value: Tensor | float, ctx: _Context) -> Tensor:
        if isinstance(value, Tensor):
            return value if value.dim() else value.expand(ctx.shape[-1:])
        return torch.full(ctx.shape[-1:], value, dtype=ctx.dtype, device=ctx.device)

    # ------------------------------------------------------------------ kernels (by kind)

    def _const(self, node: PlanNode, operands: list, ctx: _Context) -> tuple[float, float]:
        return (INF if node.formula.value else -INF), 0.0

    def _atom_kernel(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        return self._atom(node.formula, ctx), 0.0

    def _not(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        value, bound = operands[0]
        return -value, bound

    def _connective(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        mode = self.mode
        (left, lb), (right, rb) = operands
        bound = max(lb, rb) + mode.op_error
        if not isinstance(left, Tensor) and not isinstance(right, Tensor):
            return _fold_constant(node.kind, left, right), 0.0
        left_t, right_t = self._tensor(left, ctx), self._tensor(right, ctx)
        if node.kind == "and":
            return mode.min2(left_t, right_t), bound
        if node.kind == "or":
            return mode.max2(left_t, right_t), bound
        forward = mode.max2(-left_t, right_t)
        if node.kind == "implies":
            return forward, bound
        return mode.min2(forward, mode.max2(-right_t, left_t)), bound + mode.op_error

    def _window(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        value, bound = operands[0]
        past = node.op.temporal == "past"
        minimum = node.op.reduce == "min"
        values = self._full(value, ctx)
        windows = self._windows(node.interval, past, ctx)
        if past:
            out, extra = self.mode.window(values.flip(-1), windows, minimum)
            return out.flip(-1), bound + extra
        out, extra = self.mode.window(values, windows, minimum)
        return out, bound + extra

    def _until(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        mode = self.mode
        (phi, pb), (psi, qb) = operands
        past = node.op.temporal == "past"
        phi_t, psi_t = self._full(phi, ctx), self._full(psi, ctx)
        if past:
            phi_t, psi_t = phi_t.flip(-1), psi_t.flip(-1)
        windows = self._windows(node.interval, past, ctx)
        strict = node.until == "strict"  # (the plan has rewritten inclusive to non-strict)
        out, depth, window_bound = kernels.until(
            phi_t, psi_t, windows, strict, mode.min2, mode.max2, mode.range_min
        )
        bound = max(pb, qb) + max(depth * mode.op_error, window_bound + mode.op_error)
        return (out.flip(-1) if past else out), bound

    def _shift(self, node: PlanNode, operands: list, ctx: _Context) -> tuple:
        """``prev``/``next``: the operand one sample back/ahead, ``+inf`` where none is."""
        value, bound = operands[0]
        values = self._full(value, ctx)
        pad = torch.full_like(values[..., :1], INF)
        if node.kind == "prev":
            return torch.cat([pad, values[..., :-1]], dim=-1), bound
        return torch.cat([values[..., 1:], pad], dim=-1), bound

    def _tensor(self, value: Tensor | float, ctx: _Context) -> Tensor:
        if isinstance(value, Tensor):
            return value
        return torch.tensor(value, dtype=ctx.dtype, device=ctx.device)

    def _windows(self, interval: ast.Interval, past: bool, ctx: _Context) -> Windows:
        c_lo, c_hi = _common.window_constants(interval)
        key = (c_lo, c_hi, past)
        if key not in ctx.windows:
            times = -ctx.trace.times[::-1] if past else ctx.trace.times
            ctx.windows[key] = future_windows(np.ascontiguousarray(times), c_lo, c_hi)
        return ctx.windows[key]

    # ------------------------------------------------------------------ atoms

    def _atom(self, node: ast.Predicate | ast.InSet, ctx: _Context) -> Tensor | float:
        if not ast.signals_of(node):
            return _numpy_atom(node, Trace([0.0], {}))  # e.g. `1 < 2`, as the numpy engine folds
        if isinstance(node, ast.Predicate):
            left, right = self._expr(node.left, ctx), self._expr(node.right, ctx)
            if node.op in ("<", "<="):
                value = right - left
            elif node.op in (">", ">="):
                value = left - right
            else:
                value = -torch.abs(left - right)
            inexact = _uses_inexact(node.left) or _uses_inexact(node.right)
        else:
            value = _set_surrogate(node, [self._expr(a, ctx) for a in node.args], ctx)
            inexact = True
        value = self._tensor(value, ctx)
        if inexact or not bool(torch.isfinite(value).all()):
            exact = torch.as_tensor(
                _numpy_atom(node, ctx.as_numpy()), dtype=ctx.dtype, device=ctx.device
            )
            value = exact + (value - value.detach())
        return value

    def _expr(self, expr: ast.Expr, ctx: _Context) -> Tensor | float:
        if expr in ctx.expressions:
            return ctx.expressions[expr]
        if isinstance(expr, ast.Num):
            value: Tensor | float = float(expr.value)
        elif isinstance(expr, ast.Signal):
            value = ctx.trace[expr.name]
        else:
            args = [self._tensor(self._expr(a, ctx), ctx) for a in ast.children(expr)]
            value = _apply(expr, args)
        ctx.expressions[expr] = value
        return value


def _apply(expr: ast.Expr, args: list[Tensor]) -> Tensor:
    """The torch counterpart of :func:`mtlfalsify.semantics._common.apply_arith`."""
    if isinstance(expr, ast.Neg):
        return -args[0]
    if isinstance(expr, ast.BinOp):
        a, b = args
        ops = {"+": torch.add, "-": torch.sub, "*": torch.mul, "/": torch.div}
        if expr.op in ops:
            return ops[expr.op](a, b)
        return torch.pow(a, b)
    calls = {"abs": torch.abs, "sqrt": torch.sqrt, "exp": torch.exp}
    if expr.func in calls:
        return calls[expr.func](args[0])
    return (torch.minimum if expr.func == "min" else torch.maximum)(args[0], args[1])


def _uses_inexact(expr: ast.Expr) -> bool:
    if isinstance(expr, ast.BinOp) and expr.op == "^":
        return True
    if isinstance(expr, ast.Call) and expr.func in _INEXACT_CALLS:
        return True
    return any(_uses_inexact(child) for child in ast.children(expr))


def _numpy_atom(node: ast.Predicate | ast.InSet, trace: Trace) -> np.ndarray | float:
    """An atom's robustness by the shared numpy arithmetic (raises its located errors)."""
    values = lambda e: _common.evaluate_expr(e, trace, trace.times)  # noqa: E731
    if isinstance(node, ast.Predicate):
        out = _common.predicate_robustness(node.op, values(node.left), values(node.right))
        return out if isinstance(out, np.ndarray) else float(out)
    coordinates = [values(a) for a in node.args]
    shape = np.broadcast_shapes(*(np.shape(c) for c in coordinates), (len(trace),))
    return _common.set_robustness(node, _common.stack_points(coordinates, shape))


def _set_surrogate(node: ast.InSet, coordinates: list[Tensor | float], ctx: _Context) -> Tensor:
    """A differentiable signed distance with the exact gradient (polytope outside: a face's).

    Its value is replaced by the numpy engine's; the polytope's outside distance takes the
    gradient of the most violated face.
    """
    from mtlfalsify.semantics.sets import _prepare  # the validated, normalised region

    prepared = _prepare(node.region)
    y = torch.stack(
        [
            c.expand(ctx.shape) if isinstance(c, Tensor) else torch.full(ctx.shape, c)
            for c in coordinates
        ],
        dim=-1,
    ).to(dtype=ctx.dtype, device=ctx.device)

    def constant(array: object) -> Tensor:
        return torch.as_tensor(np.asarray(array), dtype=ctx.dtype, device=ctx.device)

    if hasattr(prepared, "radius"):
        distance = prepared.radius - torch.linalg.vector_norm(y - constant(prepared.center), dim=-1)
    elif hasattr(prepared, "lo"):
        lo, hi = constant(prepared.lo), constant(prepared.hi)
        excess = torch.relu(torch.maximum(lo - y, y - hi))
        outside = torch.sqrt((excess * excess).sum(-1) + 1e-300)
        margin = torch.minimum(y - lo, hi - y).amin(-1)
        distance = torch.where(excess.detach().amax(-1) > 0, -outside, margin)
    elif hasattr(prepared, "offset"):
        distance = prepared.offset - (y * constant(prepared.normal)).sum(-1)
    else:
        margins = constant(prepared.offsets) - y @ constant(prepared.normals).T
        distance = margins.amin(-1)
    return -distance if node.negated else distance


def _fold_constant(kind: str, left: float, right: float) -> float:
    if kind == "and":
        return min(left, right)
    if kind == "or":
        return max(left, right)
    forward = max(-left, right)
    return forward if kind == "implies" else min(forward, max(-right, left))


#: The torch kernel of every kind of :data:`mtlfalsify.semantics.plan.OPS`.
_KERNELS = {
    "const": TorchMonitor._const,
    "predicate": TorchMonitor._atom_kernel,
    "inset": TorchMonitor._atom_kernel,
    "not": TorchMonitor._not,
    "and": TorchMonitor._connective,
    "or": TorchMonitor._connective,
    "implies": TorchMonitor._connective,
    "iff": TorchMonitor._connective,
    "always": TorchMonitor._window,
    "eventually": TorchMonitor._window,
    "until": TorchMonitor._until,
    "historically": TorchMonitor._window,
    "once": TorchMonitor._window,
    "since": TorchMonitor._until,
    "prev": TorchMonitor._shift,
    "next": TorchMonitor._shift,
}
