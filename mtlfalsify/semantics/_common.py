"""What both robustness engines share: options, window constants, arithmetic and predicates.

The reference engine and the fast engine must compute the *same floats* so that differential
tests can assert exact equality. Everything below the temporal layer is therefore evaluated by
the one implementation in this module: arithmetic expressions (numpy, elementwise), predicate
robustness (the paper's eq. (4) with the comparison conventions of issue 2), the Boolean value
of predicates, and set predicates (signed distance, eq. (5)).

Non-finite arithmetic is an error, not a value: ``sqrt(x)`` at ``x < 0``, ``1 / x`` at
``x = 0``, or an overflow produce nan/inf, and a robustness computed from them would be
garbage (nan poisons min/max; an infinite distance claims a margin that does not exist). Such
a sample raises a :class:`~mtlfalsify.errors.TraceError` naming the expression and the first
offending sample.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import ConfigError, TraceError, did_you_mean
from mtlfalsify.syntax import ast

FloatArray = NDArray[np.float64]

#: Tolerance (in time units) with which interval endpoints are compared to timestamps.
TIME_TOLERANCE = 1e-9

#: The until/since variants, by which samples between i and the witness j must satisfy phi.
UNTIL_VARIANTS = ("strict", "non-strict", "inclusive")


def check_until_variant(until: str) -> str:
    """Return ``until`` if it is one of :data:`UNTIL_VARIANTS`, else raise a ConfigError.

    Raises:
        ConfigError: For an unknown variant, with the closest known one suggested.
    """
    if until not in UNTIL_VARIANTS:
        raise ConfigError(
            f"unknown until variant '{until}'{did_you_mean(until, UNTIL_VARIANTS)} "
            f"(known: {', '.join(UNTIL_VARIANTS)})"
        )
    return until


def window_constants(interval: ast.Interval) -> tuple[float, float]:
    """Return ``(a - tol, b + tol)`` for ``interval = [a, b]``.

    A sample j lies in the future window of sample i iff ``j >= i`` and
    ``t_i + (a - tol) <= t_j <= t_i + (b + tol)`` (floating-point sums exactly as written);
    in the past window iff ``j <= i`` and ``t_i - (b + tol) <= t_j <= t_i - (a - tol)``.
    Both engines use these two constants, so they select identical windows.
    """
    return interval.lo - TIME_TOLERANCE, interval.hi + TIME_TOLERANCE


# --------------------------------------------------------------------------- arithmetic

_BINARY = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power}
_CALLS = {"abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "min": np.minimum, "max": np.maximum}


#: :func:`format_expr` cuts its text after this many characters (a DAG of doubling ``let``s
#: has a text exponentially longer than the expression).
EXPR_TEXT_LIMIT = 1_000


def format_expr(expr: ast.Expr, max_length: int = EXPR_TEXT_LIMIT) -> str:
    """Render an expression as fully parenthesised text, for error messages.

    Iterative, and cut after ``max_length`` characters (`` ...`` appended): the work is
    bounded by the text written, not by the size of the expression's tree.
    """
    parts: list[str] = []
    length = 0
    pending: list[ast.Expr | str] = [expr]
    while pending:
        item = pending.pop()
        if isinstance(item, str):
            parts.append(item)
            length += len(item)
            if length > max_length:
                return "".join(parts)[:max_length] + " ..."
        elif isinstance(item, ast.Num):
            pending.append(repr(item.value))
        elif isinstance(item, (ast.Signal, ast.Param)):
            pending.append(item.name)
        elif isinstance(item, ast.Neg):
            pending.extend((item.operand, "-"))
        elif isinstance(item, ast.BinOp):
            pending.extend((")", item.right, f" {item.op} ", item.left, "("))
        else:
            args: list[ast.Expr | str] = [f"{item.func}("]
            for k, arg in enumerate(item.args):
                args.extend((", ", arg) if k else (arg,))
            args.append(")")
            pending.extend(reversed(args))
    return "".join(parts)


def apply_arith(
    expr: ast.Expr, operands: list[FloatArray | float], out: FloatArray | None = None
) -> FloatArray | float:
    """Apply the operation of a non-leaf expression node to its evaluated operands.

    ``^`` is ``numpy.power``; ``abs``, ``sqrt``, ``exp``, ``min``, ``max`` are the numpy
    ufuncs. ``out`` (an operand array nobody else reads) receives the result in place, except
    for ``^``: numpy's ``power`` into one of its own one-element inputs takes a fast path for
    the exponents 2, 0.5 and -1 (``b*b``, ``sqrt``, ``1/b``) that differs from ``pow`` in the
    last bit on about 5% of bases, so a one-sample trace would get other floats than a longer
    one and than the compiled engines' ``pow``.
    Floating-point warnings are silenced here because non-finite results are reported by
    :func:`check_finite` with a located message instead.
    """
    with np.errstate(all="ignore"):
        if isinstance(expr, ast.Neg):
            return np.negative(operands[0], out=out)
        if isinstance(expr, ast.BinOp):
            if expr.op == "^":
                return np.power(operands[0], operands[1])
            return _BINARY[expr.op](operands[0], operands[1], out=out)
        return _CALLS[expr.func](*operands, out=out)


def check_finite(
    expr: ast.Expr, values: FloatArray | float, times: FloatArray
) -> FloatArray | float:
    """Return ``values`` unchanged if all are finite, else raise a located TraceError.

    Raises:
        TraceError: Naming the expression, the first non-finite sample and its time, with the
            expression's spec line and column (:class:`~mtlfalsify.spec.Spec` adds the spec
            file and the trace file).
    """
    array = np.asarray(values)
    if array.ndim == 0:
        if not math.isfinite(float(array)):
            raise _non_finite_error(expr, float(array), None)
        return values
    finite = np.isfinite(array)
    if finite.all():
        return values
    flat = int(np.argmin(finite))
    index = np.unravel_index(flat, array.shape)
    sample = int(index[-1])
    trace_no = int(index[0]) if array.ndim == 2 else None
    where = f"sample {sample} (time {float(times[sample])!r})"
    if trace_no is not None:
        where += f" of trace {trace_no}"
    raise _non_finite_error(expr, float(array[index]), where)


def _non_finite_error(expr: ast.Expr, value: float, where: str | None) -> TraceError:
    text = f"expression '{format_expr(expr)}' evaluates to {value}"
    if where is not None:
        text += f" at {where}"
    span = expr.span
    return TraceError(
        text + "; robustness is undefined there",
        spec_line=span.line if span is not None else None,
        spec_column=span.column if span is not None else None,
    )


#: Operations that can turn a non-finite operand into a finite result (``exp(-inf) = 0``,
#: ``1 / inf = 0``, ``nan ^ 0 = 1``, ``min(inf, 1) = 1``): their operands are checked.
#: Every other operation propagates nan/inf to its result, which is checked further up.
_MASKING = frozenset({"exp", "/", "^", "min", "max"})


def evaluate_expr(
    expr: ast.Expr,
    signals: Mapping[str, FloatArray],
    times: FloatArray,
    cache: dict[ast.Expr, FloatArray | float] | None = None,
    scratch: frozenset[ast.Expr] = frozenset(),
) -> FloatArray | float:
    """Evaluate an arithmetic expression elementwise over the samples; all values finite.

    The result is checked with :func:`check_finite`, and so are the operands of operations
    that could hide a non-finite intermediate (:data:`_MASKING`), so ``exp(-exp(1000))`` is
    reported although it evaluates to 0. On failure the expression is re-evaluated checking
    every node, so the message names the innermost offending sub-expression. ``cache``
    (keyed by node) lets a caller evaluate shared sub-expressions once; the computed values
    of the nodes in ``scratch`` (read by exactly one parent, see :func:`single_use`) may be
    overwritten by that parent, which saves allocating a fresh array per operation.

    Raises:
        TraceError: At the first non-finite value (see :func:`check_finite`).
    """
    value = _evaluate(expr, signals, times, cache, scratch, check_all=False)
    try:
        return check_finite(expr, value, times)
    except TraceError:
        _evaluate(expr, signals, times, None, frozenset(), check_all=True)  # innermost culprit
        raise


def _evaluate(
    expr: ast.Expr,
    signals: Mapping[str, FloatArray],
    times: FloatArray,
    cache: dict[ast.Expr, FloatArray | float] | None,
    scratch: frozenset[ast.Expr],
    *,
    check_all: bool,
) -> FloatArray | float:
    """Evaluate ``expr``; check the operands of masking operations, or every node."""
    if cache is not None and expr in cache:
        return cache[expr]
    if isinstance(expr, ast.Num):
        value: FloatArray | float = float(expr.value)
    elif isinstance(expr, ast.Signal):
        value = signals[expr.name]
    else:
        children = ast.children(expr)
        operands = []
        for child in children:  # a loop, not a comprehension: one frame per nesting level
            operands.append(_evaluate(child, signals, times, cache, scratch, check_all=check_all))
        if not check_all and _operation(expr) in _MASKING:
            for child, operand in zip(children, operands, strict=True):
                if not isinstance(child, (ast.Num, ast.Signal)):
                    check_finite(child, operand, times)
        value = apply_arith(expr, operands, reusable_operand(children, operands, scratch))
        if check_all:
            check_finite(expr, value, times)
    if cache is not None:
        cache[expr] = value
    return value


def reusable_operand(
    children: tuple[ast.Expr, ...],
    operands: list[FloatArray | float],
    scratch: frozenset[ast.Expr],
) -> FloatArray | None:
    """Return an operand array that may receive its parent's result in place, or None.

    Eligible: computed by an operation (not a signal or a number), read by no one else (in
    ``scratch``), and already of the result's shape.
    """
    shape = np.broadcast_shapes(*(np.shape(v) for v in operands))
    for child, value in zip(children, operands, strict=True):
        if (
            child in scratch
            and isinstance(child, (ast.Neg, ast.BinOp, ast.Call))
            and isinstance(value, np.ndarray)
            and value.shape == shape
        ):
            return value
    return None


def single_use(atoms: Iterable[ast.Predicate | ast.InSet]) -> frozenset[ast.Expr]:
    """Return the expression nodes read by exactly one parent.

    Parents are the distinct ``atoms`` and the distinct expressions below them: each is
    evaluated once per call (values are cached by node), so it reads each child once.
    """
    readers: dict[ast.Expr, int] = {}
    seen: set[ast.Formula | ast.Expr] = set()
    pending: list[ast.Formula | ast.Expr] = list(atoms)
    while pending:
        node = pending.pop()
        if node in seen:
            continue
        seen.add(node)
        for child in ast.children(node):
            readers[child] = readers.get(child, 0) + 1
            pending.append(child)
    return frozenset(expr for expr, count in readers.items() if count == 1)


def _operation(expr: ast.Expr) -> str:
    if isinstance(expr, ast.BinOp):
        return expr.op
    return expr.func if isinstance(expr, ast.Call) else "neg"


# --------------------------------------------------------------------------- predicates


def predicate_robustness(
    op: str, left: FloatArray | float, right: FloatArray | float, out: FloatArray | None = None
) -> FloatArray | float:
    """Robustness of ``left op right`` (issue 2, paper eq. (4)).

    ``<``/``<=``: ``right - left``; ``>``/``>=``: ``left - right``; ``==``:
    ``-|left - right|``. ``out`` (an operand array nobody else reads) receives the result.
    """
    with np.errstate(over="ignore"):
        if op in ("<", "<="):
            return np.subtract(right, left, out=out)
        if op in (">", ">="):
            if isinstance(right, float) and right == 0.0:
                return left  # x - 0 is x, bit for bit; saves a pass over the trace
            return np.subtract(left, right, out=out)
        difference = np.subtract(left, right, out=out)
        if out is None:
            return np.negative(np.abs(difference))
        return np.negative(np.abs(out, out=out), out=out)


_COMPARE = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
    "==": np.equal,
}


def predicate_truth(
    op: str, left: FloatArray | float, right: FloatArray | float
) -> FloatArray | float:
    """Boolean value of ``left op right`` coded as +1.0 (holds) / -1.0 (fails).

    The +-1 coding lets the Boolean semantics reuse the min/max structure of robustness:
    ``not``/``and``/``or`` and every temporal operator are the same formulas on +-1 values.
    """
    return np.where(_COMPARE[op](left, right), 1.0, -1.0)


def set_robustness(node: ast.InSet, points: FloatArray) -> FloatArray:
    """Robustness of ``(e1..ek) in S``: the signed distance of eq. (5), negated for ``not in``.

    ``points`` has the coordinates stacked on a last axis of size k.
    """
    from mtlfalsify.semantics.sets import signed_distance  # lazy: sets imports scipy

    distance = signed_distance(node.region, points)
    return np.negative(distance) if node.negated else distance


def set_truth(node: ast.InSet, points: FloatArray) -> FloatArray:
    """Boolean value (+1/-1) of set membership: the set is closed, so a boundary point is in."""
    from mtlfalsify.semantics.sets import signed_distance

    inside = signed_distance(node.region, points) >= 0.0
    return np.where(inside != node.negated, 1.0, -1.0)


def stack_points(values: list[FloatArray | float], shape: tuple[int, ...]) -> FloatArray:
    """Broadcast each coordinate to ``shape`` and stack them on a new last axis."""
    return np.stack([np.broadcast_to(np.asarray(v, dtype=np.float64), shape) for v in values], -1)
