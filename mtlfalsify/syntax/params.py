"""Parameters of a formula: which ones it uses, the sense in which each moves robustness, binding.

A *parametric* formula holds :class:`~mtlfalsify.syntax.ast.Param` leaves (in predicates and
in the bounds of :class:`~mtlfalsify.syntax.ast.ParamInterval` time intervals). Mining
(:mod:`mtlfalsify.mining`) needs, for each parameter ``p``, the sign of the monotonicity of
``rho(phi, 0)`` in ``p``, its *polarity*; :func:`polarities` computes it from the formula's
structure alone, and rejects a parameter that pushes robustness both ways (a located
:class:`ParamError` that resolution turns into a ``SpecSemanticError``).

The rules (``+`` = robustness non-decreasing in ``p``, ``-`` = non-increasing), applied bottom
up; an operator's sign multiplies the sign of its operand:

================================  ======================================================
node                              sign of its dependence on ``p``
================================  ======================================================
``p``                             ``+``
``-e``                            flips
``e1 + e2``, ``e1 - e2``          as ``e1``; as ``e2`` (``+``) or flipped (``-``)
``e * c``, ``e / c``              as ``e`` times the sign of ``c``, a constant or an
                                  expression of known sign (``abs(v)``, ``max(v, 0)``)
``c ^ e``                         as ``e`` if ``c > 1``, flipped if ``0 < c < 1``
``min``, ``max``, ``exp``,        as each argument (non-decreasing functions)
``sqrt``
``e1 <= e2``, ``e1 < e2``         ``e2 - e1``: as ``e2``, ``e1`` flipped
``e1 >= e2``, ``e1 > e2``         ``e1 - e2``
``!phi``                          flips
``&``, ``|``, ``U`` / ``S``       as each operand (min and max are non-decreasing)
``phi -> psi``                    ``phi`` flipped, ``psi`` as is
``G[a, b]``, ``H[a, b]``          as the operand; ``a`` as is, ``b`` flipped (a longer
                                  window takes the min over more samples)
``F``, ``O``, ``U``, ``S``        as the operands; ``a`` flipped, ``b`` as is
``[a, b]``                        (the max over more samples)
================================  ======================================================

Not monotone, so an error where ``p`` occurs in them: ``==`` (robustness ``-|e1 - e2|``), set
membership (a distance), ``abs``, ``<->`` (each side is used both ways), a product or
quotient by a factor of unknown sign (``p * v``), a parameter in a divisor or in the base of
``^``. The same rules hold for the Boolean semantics (predicates coded +1/-1 under the same
min and max), and for floating-point evaluation, since IEEE rounding is monotone: the
verdict of ``check`` at the first sample is monotone in ``p`` with the same polarity.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from mtlfalsify.syntax import ast
from mtlfalsify.syntax.folding import FoldError, fold_binop, fold_call, fold_neg
from mtlfalsify.syntax.printer import format_formula, format_number

__all__ = [
    "ParamError",
    "bind",
    "bound_positions",
    "check_interval",
    "first_use",
    "params_of",
    "polarities",
    "threshold_params",
]

#: Robustness non-decreasing (+1) or non-increasing (-1) in the parameter.
INCREASING, DECREASING = 1, -1


class ParamError(ValueError):
    """A parameter is used where mining cannot handle it, or a binding gives no formula.

    Attributes:
        message: What is wrong, one line.
        span: Where (a use of the parameter, or the interval), or None.
        expected: What would be valid there, in words, or None.
    """

    def __init__(self, message: str, span: ast.Span | None, expected: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.span = span
        self.expected = expected


# --------------------------------------------------------------------------- traversal


def _children(node: ast.Formula | ast.Expr) -> tuple[ast.Formula | ast.Expr, ...]:
    """:func:`ast.children`, plus the bounds of a parametric interval (last, lo then hi)."""
    kids = ast.children(node)
    interval = getattr(node, "interval", None)
    if isinstance(interval, ast.ParamInterval):
        return (*kids, interval.lo, interval.hi)
    return kids


def _position(span: ast.Span | None) -> tuple[float, float]:
    return (span.line, span.column) if span else (math.inf, math.inf)


def params_of(node: ast.Formula | ast.Expr) -> dict[str, ast.Param]:
    """Return the parameters a formula uses, by name, in the order they are declared.

    Linear in the number of distinct nodes; the bounds of parametric intervals count.
    """
    found: dict[str, ast.Param] = {}

    def collect(current: ast.Formula | ast.Expr, _below: list[None]) -> None:
        if isinstance(current, ast.Param):
            found.setdefault(current.name, current)

    ast.fold(node, _children, collect)
    return dict(sorted(found.items(), key=lambda item: (_position(item[1].decl_span), item[0])))


def first_use(node: ast.Formula | ast.Expr, name: str) -> ast.Span | None:
    """Where parameter ``name`` is first used in the source text, or None."""
    spans: list[ast.Span] = []

    def collect(current: ast.Formula | ast.Expr, _below: list[None]) -> None:
        if isinstance(current, ast.Param) and current.name == name and current.span:
            spans.append(current.span)

    ast.fold(node, _children, collect)
    return min(spans, key=_position, default=None)


def bound_positions(node: ast.Formula) -> dict[str, frozenset[str]]:
    """Where each parameter occurs in time-interval bounds.

    Returns:
        Name -> a subset of ``{"lo", "hi", "expr"}``: ``"lo"``/``"hi"`` where the
        parameter is a whole lower/upper bound (``[p, 10]``, ``[0, p]``), ``"expr"`` where it
        is part of a bound expression (``[0, 2 * p]``). Parameters in no bound are absent.
        A parameter that is only ever the whole upper (or lower) bound changes the verdict
        only where a window's end crosses a sample, so mining searches the sample-time
        differences for it.
    """
    found: dict[str, set[str]] = {}

    def collect(current: ast.Formula | ast.Expr, _below: list[None]) -> None:
        interval = getattr(current, "interval", None)
        if isinstance(interval, ast.ParamInterval):
            for position, bound in (("lo", interval.lo), ("hi", interval.hi)):
                for name in params_of(bound):
                    found.setdefault(name, set()).add(
                        position if isinstance(bound, ast.Param) else "expr"
                    )

    ast.fold(node, ast.children, collect)
    return {name: frozenset(positions) for name, positions in found.items()}


def threshold_params(node: ast.Formula) -> frozenset[str]:
    """The parameters that occur in predicates (outside interval bounds)."""
    names: set[str] = set()

    def collect(current: ast.Formula | ast.Expr, _below: list[None]) -> None:
        if isinstance(current, ast.Param):
            names.add(current.name)

    ast.fold(node, ast.children, collect)
    return frozenset(names)


# --------------------------------------------------------------------------- polarity

#: Per parameter: the sign of the dependence and the span of one use with that sign.
_Deps = dict[str, tuple[int, ast.Span | None]]
#: What the pass computes for a node: its dependence, and for a parameter-free number
#: expression its sign (+1: never negative, -1: never positive, None: unknown).
_Info = tuple[_Deps, int | None]

_WORDS = {INCREASING: "increases", DECREASING: "decreases"}


def _where(span: ast.Span | None) -> str:
    return f"line {span.line}, column {span.column}" if span else "another use"


def _merge(*parts: _Deps) -> _Deps:
    """The dependence of a node that is non-decreasing in each of ``parts``."""
    out: _Deps = {}
    for part in parts:
        for name, (sign, span) in part.items():
            if name not in out:
                out[name] = (sign, span)
                continue
            other_sign, other_span = out[name]
            if other_sign == sign:
                if _position(span) < _position(other_span):
                    out[name] = (sign, span)
                continue
            # report at the later use; name the earlier one
            here, there = (span, other_span)
            here_sign = sign
            if _position(span) < _position(other_span):
                here, there, here_sign = other_span, span, other_sign
            if here == there:
                detail = "through this use, which the formula reads both ways"
            else:
                detail = f"here, and {_WORDS[-here_sign]} with it at {_where(there)}"
            raise ParamError(
                f"parameter '{name}' has mixed polarity: robustness {_WORDS[here_sign]} with "
                f"{name} {detail}; a mined parameter must move robustness one way only",
                here,
                "each parameter used in one sense (see docs/mining.md)",
            )
    return out


def _scaled(deps: _Deps, sign: int) -> _Deps:
    return deps if sign > 0 else {name: (-s, span) for name, (s, span) in deps.items()}


def _first_use(deps: _Deps) -> tuple[str, ast.Span | None]:
    name = min(deps, key=lambda n: _position(deps[n][1]))
    return name, deps[name][1]


def _not_monotone(deps: _Deps, what: str, expected: str | None = None) -> ParamError:
    name, span = _first_use(deps)
    return ParamError(
        f"parameter '{name}' is used in {what}, which is not monotone in {name}", span, expected
    )


def _sign_of_product(a: int | None, b: int | None) -> int | None:
    return None if a is None or b is None else a * b


def _call_sign(func: str, signs: list[int | None]) -> int | None:
    """The sign of a parameter-free call from the signs of its arguments."""
    if func in ("abs", "sqrt", "exp"):
        return INCREASING
    if func == "min":
        if DECREASING in signs:
            return DECREASING
        return INCREASING if all(s == INCREASING for s in signs) else None
    # max
    if INCREASING in signs:
        return INCREASING
    return DECREASING if all(s == DECREASING for s in signs) else None


def _binop_info(node: ast.BinOp, left: _Info, right: _Info) -> _Info:
    (ldeps, lsign), (rdeps, rsign) = left, right
    if not ldeps and not rdeps:
        return {}, _param_free_binop_sign(node, lsign, rsign)
    if node.op == "+":
        return _merge(ldeps, rdeps), None
    if node.op == "-":
        return _merge(ldeps, _scaled(rdeps, DECREASING)), None
    if node.op == "*":
        if ldeps and rdeps:
            raise _not_monotone(
                {**rdeps, **ldeps},
                f"a product of two parameter expressions ({format_formula(node)})",
                "a parameter times a constant",
            )
        deps, factor = (ldeps, rsign) if ldeps else (rdeps, lsign)
        other = node.right if ldeps else node.left
        if factor is None:
            raise _unknown_sign(deps, node, other)
        return _scaled(deps, factor), None
    if node.op == "/":
        if rdeps:
            raise _not_monotone(rdeps, f"a divisor ({format_formula(node)})", None)
        if rsign is None:
            raise _unknown_sign(ldeps, node, node.right)
        return _scaled(ldeps, rsign), None
    # "^": c ^ e with a constant base c > 0
    if ldeps:
        raise _not_monotone(
            ldeps, f"the base of a power ({format_formula(node)})", "a constant base, c ^ p"
        )
    if not isinstance(node.left, ast.Num) or node.left.value <= 0:
        raise _not_monotone(
            rdeps,
            f"the exponent of a power whose base is not a positive constant "
            f"({format_formula(node)})",
            "a constant base c > 0",
        )
    base = node.left.value
    if base == 1:
        return {}, INCREASING
    return _scaled(rdeps, INCREASING if base > 1 else DECREASING), None


def _unknown_sign(deps: _Deps, node: ast.BinOp, factor: ast.Expr) -> ParamError:
    name, span = _first_use(deps)
    text = format_formula(factor)
    return ParamError(
        f"parameter '{name}' is scaled by '{text}' in '{format_formula(node)}', whose sign is "
        f"unknown, so robustness is not monotone in {name}; if {text} is never negative, "
        f"write abs({text}) or max({text}, 0) there",
        span,
        "a constant factor, or one of known sign",
    )


def _param_free_binop_sign(node: ast.BinOp, lsign: int | None, rsign: int | None) -> int | None:
    """The sign of a parameter-free ``left op right`` (+1 never negative, -1 never positive)."""
    if node.op == "+":
        return lsign if lsign == rsign else None
    if node.op == "-":
        if lsign is not None and rsign is not None and lsign != rsign:
            return lsign
        return None
    if node.op in ("*", "/"):
        return _sign_of_product(lsign, rsign)
    # "^": an even integer power, or a base never negative
    right = node.right
    if isinstance(right, ast.Num) and right.value % 2 == 0:
        return INCREASING
    return INCREASING if lsign == INCREASING else None


def _expr_info(node: ast.Expr, below: list[_Info]) -> _Info:
    if isinstance(node, ast.Param):
        return {node.name: (INCREASING, node.span)}, None
    if isinstance(node, ast.Num):
        return {}, INCREASING if node.value >= 0 else DECREASING
    if isinstance(node, ast.Signal):
        return {}, None
    if isinstance(node, ast.Neg):
        deps, sign = below[0]
        return _scaled(deps, DECREASING), None if sign is None else -sign
    if isinstance(node, ast.BinOp):
        return _binop_info(node, below[0], below[1])
    assert isinstance(node, ast.Call)
    deps = [d for d, _ in below]
    if not any(deps):
        return {}, _call_sign(node.func, [s for _, s in below])
    if node.func == "abs":
        raise _not_monotone(
            _merge(*deps), f"abs ({format_formula(node)})", "a monotone function of it"
        )
    return _merge(*deps), None  # min, max, exp, sqrt are non-decreasing in every argument


def _formula_info(node: ast.Formula, below: list[_Info]) -> _Info:
    deps = [d for d, _ in below]
    if isinstance(node, ast.Const):
        return {}, None
    if isinstance(node, ast.Predicate):
        left, right = deps
        if node.op == "==":
            if left or right:
                raise _not_monotone(
                    {**right, **left},
                    f"an equality ({format_formula(node)}: robustness -|e1 - e2|)",
                    "<= or >=",
                )
            return {}, None
        if node.op in ("<", "<="):
            return _merge(right, _scaled(left, DECREASING)), None
        return _merge(left, _scaled(right, DECREASING)), None
    if isinstance(node, ast.InSet):
        if any(deps):
            raise _not_monotone(
                next(d for d in deps if d), "a set membership (a signed distance)", None
            )
        return {}, None
    if isinstance(node, ast.Not):
        return _scaled(deps[0], DECREASING), None
    if isinstance(node, (ast.Prev, ast.Next)):
        return deps[0], None
    if isinstance(node, (ast.Rise, ast.Fall)):
        if any(deps):
            raise _not_monotone(
                deps[0], f"a {type(node).__name__.lower()} (it reads phi both ways)", None
            )
        return {}, None
    if isinstance(node, (ast.And, ast.Or)):
        return _merge(*deps), None
    if isinstance(node, ast.Implies):
        return _merge(_scaled(deps[0], DECREASING), deps[1]), None
    if isinstance(node, ast.Iff):
        if any(deps):
            raise _not_monotone(
                next(d for d in deps if d),
                "an equivalence (<-> reads each side both ways)",
                "-> in one direction",
            )
        return {}, None
    # temporal: the operand(s), then the bounds of a parametric interval
    parametric = isinstance(node.interval, ast.ParamInterval)
    operands = deps[:-2] if parametric else deps
    if not parametric:
        return _merge(*operands), None
    lo, hi = deps[-2], deps[-1]
    window_min = isinstance(node, (ast.Always, ast.Historically))
    lo_sign, hi_sign = (INCREASING, DECREASING) if window_min else (DECREASING, INCREASING)
    return _merge(*operands, _scaled(lo, lo_sign), _scaled(hi, hi_sign)), None


def _combine(node: ast.Formula | ast.Expr, below: list[_Info]) -> _Info:
    if isinstance(node, ast.EXPR_TYPES):
        return _expr_info(node, below)  # type: ignore[arg-type]
    return _formula_info(node, below)  # type: ignore[arg-type]


def polarities(formula: ast.Formula) -> dict[str, int]:
    """Return, per parameter, the sign of the monotonicity of robustness in it.

    ``+1`` when ``rho(formula, i)`` is non-decreasing in ``p`` at every sample ``i`` and
    every trace (so the values that satisfy a trace form an interval ``[p*, hi]``), ``-1``
    when non-increasing (``[lo, p*]``); by the rules of the module docstring.

    Raises:
        ParamError: A parameter of mixed polarity (located at the later of two uses of
            opposite sense), or one used where robustness is not monotone in it.
    """
    deps, _ = ast.fold(formula, _children, _combine)
    return {name: deps[name][0] for name in params_of(formula) if name in deps}


# --------------------------------------------------------------------------- binding


def _assignment(values: Mapping[str, float]) -> str:
    return ", ".join(f"{name} = {format_number(value)}" for name, value in values.items())


def _rebuild(
    node: ast.Formula | ast.Expr, kids: list, values: Mapping[str, float]
) -> ast.Formula | ast.Expr:
    """``node`` with its children replaced by ``kids`` (numbers folded, intervals resolved)."""
    if isinstance(node, ast.Param):
        return ast.Num(float(values[node.name]), node.span) if node.name in values else node
    if all(new is old for new, old in zip(kids, _children(node), strict=True)):
        return node
    try:
        if isinstance(node, ast.Neg):
            return fold_neg(kids[0], node.span)
        if isinstance(node, ast.BinOp):
            return fold_binop(node.op, kids[0], kids[1], node.span)
        if isinstance(node, ast.Call):
            return fold_call(node.func, tuple(kids), node.span)
    except FoldError as error:
        raise ParamError(f"with {_assignment(values)}, {error}", node.span) from None
    if isinstance(node, ast.InSet):
        return dataclasses.replace(node, args=tuple(kids))
    if isinstance(node, (ast.Not, *ast.WINDOW_OPERATORS, *ast.SAMPLE_OPERATORS.values())):
        changes: dict[str, object] = {"child": kids[0]}
    else:
        changes = {"left": kids[0], "right": kids[1]}
    interval = getattr(node, "interval", None)
    if isinstance(interval, ast.ParamInterval):
        changes["interval"] = _interval(interval, kids[-2], kids[-1], values)
    return dataclasses.replace(node, **changes)  # type: ignore[type-var]


def _interval(
    written: ast.ParamInterval, lo: ast.Expr, hi: ast.Expr, values: Mapping[str, float]
) -> ast.Interval | ast.ParamInterval:
    """The interval once bound: an :class:`ast.Interval` when both bounds are numbers."""
    if not (isinstance(lo, ast.Num) and isinstance(hi, ast.Num)):
        return ast.ParamInterval(lo, hi, written.span)
    a, b = lo.value, hi.value
    with_values = f"with {_assignment(values)}, "
    for value, bound in ((a, lo), (b, hi)):
        if value < 0:
            raise ParamError(
                f"{with_values}interval bound {format_number(value)} is negative",
                bound.span or written.span,
                "a bound >= 0 over the parameter's whole range",
            )
    if math.isinf(a):
        raise ParamError(
            f"{with_values}the lower interval bound is infinite", written.span, "a finite number"
        )
    if a > b:
        raise ParamError(
            f"{with_values}the interval [{format_number(a)}, {format_number(b)}] is empty: "
            "the lower bound exceeds the upper",
            written.span,
            "[a, b] with a <= b over the parameters' whole ranges",
        )
    return ast.Interval(a, b, written.span)


def bind(formula: ast.Formula, values: Mapping[str, float]) -> ast.Formula:
    """Substitute numbers for parameters: ``phi[p := v]``, constants refolded.

    Parameters not in ``values`` stay; a formula with every parameter bound is an ordinary
    resolved formula that the engines evaluate. Shared sub-formulas stay shared, and a
    sub-formula without the bound parameters is returned as the same object.

    Args:
        formula: A (parametric) resolved formula.
        values: Parameter name -> a finite number.

    Raises:
        ParamError: A value is not finite, a constant folds to no value (``1 / p`` at 0),
            or an interval bound becomes negative, infinite (lower) or crosses the other.
    """
    for name, value in values.items():
        if not math.isfinite(value):
            raise ParamError(f"parameter '{name}' needs a finite value, got {value}", None)
    return _bind(formula, values)  # type: ignore[return-value]


def _bind(node: ast.Formula | ast.Expr, values: Mapping[str, float]) -> ast.Formula | ast.Expr:
    return ast.fold(node, _children, lambda current, kids: _rebuild(current, kids, values))


def check_interval(interval: ast.ParamInterval) -> None:
    """Check a parametric interval at the corners of its parameters' ranges.

    With each bound a monotone function of its parameters (:func:`polarities` rejects the
    rest), a bound's extremes over the ranges are at the corners of the box
    ``[lo_1, hi_1] x ... x [lo_k, hi_k]``: an interval valid at every corner has
    ``0 <= lo`` and a finite ``lo`` everywhere, and ``lo <= hi`` everywhere when the two
    bounds are affine in the parameters (``[0, p]``, ``[p, 10]``, ``[p, p + 2]``). Binding
    checks the interval again for the values actually used.

    Raises:
        ParamError: The interval is invalid at some corner (the message gives the values).
    """
    used = {**params_of(interval.lo), **params_of(interval.hi)}
    corners: list[dict[str, float]] = [{}]
    for name, param in used.items():
        corners = [{**c, name: v} for c in corners for v in dict.fromkeys((param.lo, param.hi))]
    for corner in corners:
        lo, hi = (_bind(bound, corner) for bound in (interval.lo, interval.hi))
        _interval(interval, lo, hi, corner)  # type: ignore[arg-type]
