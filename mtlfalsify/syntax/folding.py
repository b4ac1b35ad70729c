"""Constant folding of arithmetic: ``2 * a_max`` becomes ``Num(20.0)`` during resolution.

Resolved formulas contain no constant subexpression other than a single :class:`~ast.Num`:
an operation whose operands are all numbers is evaluated here with the real-number meaning
the engines give it (``^`` is :func:`math.pow`, ``/`` true division). A constant that has no
real value (``1 / 0``, ``sqrt(-1)``, ``(-8) ^ 0.5``, ``inf - inf``) or that overflows a float
(``exp(1000)``) is an error rather than a NaN or infinity silently planted in a spec.
Literal ``inf`` is allowed and propagates (``inf + 1`` is ``inf``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mtlfalsify.syntax import ast
from mtlfalsify.syntax.printer import format_number

__all__ = ["FoldError", "fold_binop", "fold_call", "fold_neg"]


class FoldError(ValueError):
    """A constant subexpression has no finite-or-literal-infinite real value."""


_BINARY: dict[str, Callable[[float, float], float]] = {
    "+": lambda a, b: a + b,
    "-": lambda a, b: a - b,
    "*": lambda a, b: a * b,
    "/": lambda a, b: a / b,
    "^": math.pow,
}
_FUNCTIONS: dict[str, Callable[..., float]] = {
    "abs": abs,
    "sqrt": math.sqrt,
    "exp": math.exp,
    "min": min,
    "max": max,
}


def _evaluate(text: str, function: Callable[..., float], values: tuple[float, ...]) -> float:
    """Apply ``function`` to constant operands; raise :class:`FoldError` if not real/finite.

    Args:
        text: The operation as the user would read it, for the message (``"1 / 0"``).
        function: The real function.
        values: Its constant operands.
    """
    try:
        result = float(function(*values))
    except ZeroDivisionError:
        raise FoldError(f"constant {text} divides by zero") from None
    except OverflowError:
        raise FoldError(f"constant {text} overflows a float") from None
    except ValueError:
        raise FoldError(f"constant {text} has no real value") from None
    if math.isnan(result):
        raise FoldError(f"constant {text} has no real value")
    if math.isinf(result) and all(math.isfinite(v) for v in values):
        raise FoldError(f"constant {text} overflows a float")
    return result


def fold_neg(operand: ast.Expr, span: ast.Span | None) -> ast.Expr:
    """Return ``-operand``: ``Num(-v)`` for a constant (so ``-3`` is ``Num(-3.0)``)."""
    if isinstance(operand, ast.Num):
        return ast.Num(-operand.value, span)
    return ast.Neg(operand, span)


def fold_binop(op: str, left: ast.Expr, right: ast.Expr, span: ast.Span | None) -> ast.Expr:
    """Return ``left op right``, evaluated when both operands are constants.

    Raises:
        FoldError: The constant result is undefined or overflows.
    """
    if isinstance(left, ast.Num) and isinstance(right, ast.Num):
        text = f"{format_number(left.value)} {op} {format_number(right.value)}"
        return ast.Num(_evaluate(text, _BINARY[op], (left.value, right.value)), span)
    return ast.BinOp(op, left, right, span)


def fold_call(func: str, args: tuple[ast.Expr, ...], span: ast.Span | None) -> ast.Expr:
    """Return ``func(args)``, evaluated when every argument is a constant.

    Raises:
        FoldError: The constant result is undefined or overflows.
    """
    if all(isinstance(arg, ast.Num) for arg in args):
        values = tuple(arg.value for arg in args)  # type: ignore[union-attr]
        text = f"{func}({', '.join(format_number(v) for v in values)})"
        return ast.Num(_evaluate(text, _FUNCTIONS[func], values), span)
    return ast.Call(func, args, span)
