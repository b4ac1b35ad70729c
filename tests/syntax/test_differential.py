"""Differential tests: our parser against Python's on the fragment where they agree.

Python's arithmetic grammar has our precedence and associativity, with ``**`` for ``^``
(``-x**2 == -(x**2)``, ``2**-1``, right-associative ``**``, unary minus above ``* /``), and
its ``not``/``and``/``or`` have the precedence of our ``!``/``&``/``|``. So random texts,
written with random spacing and redundant parentheses, must fold (arithmetic) or evaluate
(Booleans) exactly as Python evaluates their translation. Python's parser is the peer here.
"""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.errors import SpecSemanticError
from mtlfalsify.syntax import ast, parse_formula

SETTINGS = settings(max_examples=300, deadline=None)

spaces = st.sampled_from(["", " ", "  "])


@st.composite
def wrap(draw, pairs):
    """Maybe put redundant parentheses around a drawn (ours, python) text pair."""
    ours, python = draw(pairs)
    if draw(st.booleans()):
        return f"({ours})", f"({python})"
    return ours, python


# Python gets Real literals, so that 10 ** 10 ** 10 overflows as a float instead of
# computing a ten-billion-digit integer, and powers stay real
numbers = st.sampled_from(["0", "1", "2", "3", "0.5", "2.5", "10", "1e-3", ".25", "4."]).map(
    lambda text: (text, f"Real({float(text)!r})")
)


def _extend_arithmetic(children):
    @st.composite
    def binary(draw):
        op = draw(st.sampled_from(["+", "-", "*", "/", "^"]))
        (left, py_left), (right, py_right) = draw(children), draw(children)
        gap = draw(spaces)
        py_op = "**" if op == "^" else op
        return f"{left}{gap}{op}{gap}{right}", f"{py_left} {py_op} {py_right}"

    @st.composite
    def negation(draw):
        operand, py_operand = draw(children)
        return f"-{draw(spaces)}{operand}", f"-{py_operand}"

    @st.composite
    def call(draw):
        func = draw(st.sampled_from(["abs", "sqrt", "exp", "min", "max"]))
        args = [draw(children) for _ in range(ast.FUNCTIONS[func])]
        ours = ", ".join(a for a, _ in args)
        python = ", ".join(p for _, p in args)
        return f"{func}({ours})", f"{func}({python})"

    return wrap(st.one_of(binary(), negation(), call()))


arithmetic_texts = st.recursive(numbers, _extend_arithmetic, max_leaves=8)


class Real(float):
    """A float whose power is real or an error (``math.pow``), never a complex number.

    Python's ``(-1.0) ** 0.5`` is complex, and ``abs`` of it real again; the language has
    only real numbers. Every operator returns ``Real``, so the texts keep Python's own
    precedence while the arithmetic stays real.
    """

    def __add__(self, other):
        return Real(float(self) + other)

    def __radd__(self, other):
        return Real(other + float(self))

    def __sub__(self, other):
        return Real(float(self) - other)

    def __rsub__(self, other):
        return Real(other - float(self))

    def __mul__(self, other):
        return Real(float(self) * other)

    def __rmul__(self, other):
        return Real(other * float(self))

    def __truediv__(self, other):
        return Real(float(self) / other)

    def __rtruediv__(self, other):
        return Real(other / float(self))

    def __pow__(self, other):
        return Real(math.pow(self, other))

    def __rpow__(self, other):
        return Real(math.pow(other, self))

    def __neg__(self):
        return Real(-float(self))


PYTHON_NAMES = {
    "Real": Real,
    "abs": lambda v: Real(abs(v)),
    "min": lambda a, b: Real(min(a, b)),
    "max": lambda a, b: Real(max(a, b)),
    "sqrt": lambda v: Real(math.sqrt(v)),
    "exp": lambda v: Real(math.exp(v)),
}


def _python_value(python_text):
    """Python's value of the text, or None where ours must refuse (no real, finite value)."""
    try:
        value = eval(python_text, PYTHON_NAMES)  # the texts come from the strategies here
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    if math.isnan(value) or math.isinf(value):
        return None
    return float(value)


@SETTINGS
@given(arithmetic_texts)
def test_constant_arithmetic_folds_like_python(texts):
    ours, python = texts
    expected = _python_value(python)
    if expected is None:
        with pytest.raises(SpecSemanticError, match=r"divides by zero|no real value|overflows"):
            parse_formula(f"x < {ours}")
    else:
        assert parse_formula(f"x < {ours}").right == ast.Num(expected), (ours, python)


booleans = st.sampled_from([("true", "True"), ("false", "False")])


def _extend_boolean(children):
    @st.composite
    def binary(draw):
        ours_op, py_op = draw(
            st.sampled_from([("&", "and"), ("and", "and"), ("|", "or"), ("or", "or")])
        )
        (left, py_left), (right, py_right) = draw(children), draw(children)
        gap = " " if ours_op.isalpha() else draw(spaces)
        return f"{left}{gap}{ours_op}{gap}{right}", f"{py_left} {py_op} {py_right}"

    @st.composite
    def negation(draw):
        operand, py_operand = draw(children)
        ours_op = draw(st.sampled_from(["!", "not "]))
        return f"{ours_op}{operand}", f"not {py_operand}"

    return wrap(st.one_of(binary(), negation()))


boolean_texts = st.recursive(booleans, _extend_boolean, max_leaves=10)


def _truth(formula):
    """A naive evaluator of variable-free Boolean formulas (the reference)."""
    if isinstance(formula, ast.Const):
        return formula.value
    if isinstance(formula, ast.Not):
        return not _truth(formula.child)
    if isinstance(formula, ast.And):
        return _truth(formula.left) and _truth(formula.right)
    assert isinstance(formula, ast.Or), formula
    return _truth(formula.left) or _truth(formula.right)


@SETTINGS
@given(boolean_texts)
def test_boolean_precedence_matches_python(texts):
    ours, python = texts
    assert _truth(parse_formula(ours)) == eval(python), (ours, python)
