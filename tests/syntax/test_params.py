"""``param`` declarations: parsing, resolution, polarity, binding and the canonical text."""

# ruff: noqa: E501 -- each golden string is one rendered line, so it reads like the terminal

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, reject, settings
from hypothesis import strategies as st

from mtlfalsify.errors import SpecSemanticError, SpecSyntaxError, TraceError
from mtlfalsify.semantics import reference
from mtlfalsify.syntax import ast, parse_formula, parse_specs
from mtlfalsify.syntax.params import (
    ParamError,
    bind,
    bound_positions,
    params_of,
    polarities,
    threshold_params,
)
from mtlfalsify.syntax.parser import parse_module
from mtlfalsify.syntax.printer import format_formula, format_module, format_specs
from mtlfalsify.trace import Trace

from .strategies import SIGNAL_NAMES, formulas, sets_of

P = ast.Param("p", 0.0, 10.0)
x, y = ast.Signal("x"), ast.Signal("y")


def spec(text: str) -> ast.Formula:
    (formula,) = parse_specs(text, "specs/f.mtl").values()
    return formula


# ---------------------------------------------------------------------------- resolution


def test_a_param_is_a_leaf_of_the_formula():
    assert spec("param p in [0, 10]\nspec s = G (x <= p)") == ast.Always(ast.Predicate("<=", x, P))


def test_param_ranges_fold_constants_and_params_enter_arithmetic():
    formula = spec("const k = 2\nparam p in [0, 5 * k]\nspec s = gap >= p * k + 1")
    assert formula == ast.Predicate(
        ">=",
        ast.Signal("gap"),
        ast.BinOp("+", ast.BinOp("*", P, ast.Num(2.0)), ast.Num(1.0)),
    )


def test_a_param_in_a_time_bound_makes_a_param_interval():
    formula = spec("param T in [1, 3]\nspec s = F[0, T] (x > 0) & G[T, 5] (y > 0)")
    t = ast.Param("T", 1.0, 3.0)
    assert formula.left.interval == ast.ParamInterval(ast.Num(0.0), t)
    assert formula.right.interval == ast.ParamInterval(t, ast.Num(5.0))
    assert bound_positions(formula) == {"T": {"lo", "hi"}}
    assert threshold_params(formula) == set()
    scaled = spec("param T in [1, 3]\nspec s = F[0, 2 * T] (x < T)")
    assert bound_positions(scaled) == {"T": {"expr"}}
    assert threshold_params(scaled) == {"T"}


def test_lets_carry_params_to_every_use():
    formula = spec("param p in [0, 1]\nlet near = x <= p\nspec s = G near & F near")
    assert params_of(formula) == {"p": ast.Param("p", 0.0, 1.0)}


def test_params_are_ordered_as_declared():
    formula = spec("param b in [0, 1]\nparam a in [0, 1]\nspec s = x <= a & y <= b")
    assert list(params_of(formula)) == ["b", "a"]


def test_param_is_a_keyword():
    with pytest.raises(SpecSyntaxError, match="'param' is a keyword"):
        parse_specs("let param = 1\nspec s = x > 0")


def test_parse_formula_takes_params_by_argument():
    assert parse_formula("x <= p", params={"p": (0, 10)}) == ast.Predicate("<=", x, P)


ERRORS = [
    pytest.param(
        "param p in [0, 10]\nspec s = x <= p & y >= p",
        "specs/f.mtl:2:24: error: parameter 'p' has mixed polarity: robustness decreases with p here, and increases with it at line 2, column 15; a mined parameter must move robustness one way only; expected each parameter used in one sense (see docs/mining.md)\n"
        "    spec s = x <= p & y >= p\n"
        "                           ^",
        id="mixed_thresholds",
    ),
    pytest.param(
        "param T in [0, 5]\nspec s = F[0, T] (x > 0) & G[0, T] (y > 0)",
        "specs/f.mtl:2:33: error: parameter 'T' has mixed polarity: robustness decreases with T here, and increases with it at line 2, column 15; a mined parameter must move robustness one way only; expected each parameter used in one sense (see docs/mining.md)\n"
        "    spec s = F[0, T] (x > 0) & G[0, T] (y > 0)\n"
        "                                    ^",
        id="mixed_bounds",
    ),
    pytest.param(
        "param p in [0, 1]\nspec s = F[p, p + 1] (x > 0)",
        "specs/f.mtl:2:15: error: parameter 'p' has mixed polarity: robustness increases with p here, and decreases with it at line 2, column 12; a mined parameter must move robustness one way only; expected each parameter used in one sense (see docs/mining.md)\n"
        "    spec s = F[p, p + 1] (x > 0)\n"
        "                  ^",
        id="sliding_window",
    ),
    pytest.param(
        "param p in [0, 1]\nlet a = x < p\nspec s = a & !a",
        "specs/f.mtl:2:13: error: parameter 'p' has mixed polarity: robustness decreases with p through this use, which the formula reads both ways; a mined parameter must move robustness one way only; expected each parameter used in one sense (see docs/mining.md)\n"
        "    let a = x < p\n"
        "                ^",
        id="let_both_ways",
    ),
    pytest.param(
        "param p in [0, 10]\nspec s = x == p",
        "specs/f.mtl:2:15: error: parameter 'p' is used in an equality (x == p: robustness -|e1 - e2|), which is not monotone in p; expected <= or >=\n"
        "    spec s = x == p\n"
        "                  ^",
        id="equality",
    ),
    pytest.param(
        "param p in [0, 10]\nspec s = G (v * p <= gap)",
        "specs/f.mtl:2:17: error: parameter 'p' is scaled by 'v' in 'v * p', whose sign is unknown, so robustness is not monotone in p; if v is never negative, write abs(v) or max(v, 0) there; expected a constant factor, or one of known sign\n"
        "    spec s = G (v * p <= gap)\n"
        "                    ^",
        id="unknown_factor",
    ),
    pytest.param(
        "param p in [0, 10]\nspec s = abs(x - p) > 1",
        "specs/f.mtl:2:18: error: parameter 'p' is used in abs (abs(x - p)), which is not monotone in p; expected a monotone function of it\n"
        "    spec s = abs(x - p) > 1\n"
        "                     ^",
        id="abs",
    ),
    pytest.param(
        "param p in [1, 10]\nspec s = x / p > 1",
        "specs/f.mtl:2:14: error: parameter 'p' is used in a divisor (x / p), which is not monotone in p\n"
        "    spec s = x / p > 1\n"
        "                 ^",
        id="divisor",
    ),
    pytest.param(
        "param p in [0, 1]\nset u = box(lo=[0], hi=[1])\nspec s = x + p in u",
        "specs/f.mtl:3:14: error: parameter 'p' is used in a set membership (a signed distance), which is not monotone in p\n"
        "    spec s = x + p in u\n"
        "                 ^",
        id="membership",
    ),
    pytest.param(
        "param p in [0, 1]\nspec s = x < p <-> y > 0",
        "specs/f.mtl:2:14: error: parameter 'p' is used in an equivalence (<-> reads each side both ways), which is not monotone in p; expected -> in one direction\n"
        "    spec s = x < p <-> y > 0\n"
        "                 ^",
        id="iff",
    ),
    pytest.param(
        "param p in [0, 10]\nspec s = G[p, 5] (x > 0)",
        "specs/f.mtl:2:11: error: with p = 10, the interval [10, 5] is empty: the lower bound exceeds the upper; expected [a, b] with a <= b over the parameters' whole ranges\n"
        "    spec s = G[p, 5] (x > 0)\n"
        "              ^",
        id="interval_empty_at_range_end",
    ),
    pytest.param(
        "param p in [0, 10]\nspec s = G[0, p - 1] (x > 0)",
        "specs/f.mtl:2:15: error: with p = 0, interval bound -1 is negative; expected a bound >= 0 over the parameter's whole range\n"
        "    spec s = G[0, p - 1] (x > 0)\n"
        "                  ^",
        id="interval_negative",
    ),
    pytest.param(
        "param p in [0, 10]\nconst c = 2 * p",
        "specs/f.mtl:2:15: error: constant 'c' may use only numbers and constants, not parameter 'p'; expected a constant expression\n"
        "    const c = 2 * p\n"
        "                  ^",
        id="const_of_param",
    ),
    pytest.param(
        "param p in [0, inf]\nspec s = x > p",
        "specs/f.mtl:1:16: error: the range of parameter 'p' must be finite; expected a number\n"
        "    param p in [0, inf]\n"
        "                   ^",
        id="infinite_range",
    ),
    pytest.param(
        "param p in [3, 1]\nspec s = x > p",
        "specs/f.mtl:1:12: error: empty range [3, 1] of parameter 'p': the lower bound exceeds the upper; expected [lo, hi] with lo <= hi\n"
        "    param p in [3, 1]\n"
        "               ^",
        id="empty_range",
    ),
    pytest.param(
        "param p in [0, x]\nspec s = x > p",
        "specs/f.mtl:1:16: error: the range of parameter 'p' may use only numbers and constants, not signal 'x'; expected a constant expression\n"
        "    param p in [0, x]\n"
        "                   ^",
        id="signal_in_range",
    ),
    pytest.param(
        "param p in [0, 1]\nspec s = G p",
        "specs/f.mtl:2:12: error: parameter 'p' is a number, but a formula is needed here; expected a comparison such as 'x > 0', a set membership, true or false\n"
        "    spec s = G p\n"
        "               ^",
        id="param_as_formula",
    ),
    pytest.param(
        "let p = x\nparam p in [0, 2]\nspec s = x > p",
        "specs/f.mtl:2:7: error: 'p' is already defined on line 1; expected a new name\n"
        "    param p in [0, 2]\n"
        "          ^",
        id="redefined",
    ),
    pytest.param(
        "spec s = x > p\nparam p in [0, 1]",
        "specs/f.mtl:1:14: error: 'p' is used before its definition on line 2; expected names defined above this line\n"
        "    spec s = x > p\n"
        "                 ^",
        id="used_before",
    ),
    pytest.param(
        "param p in [0, 1]\nspec s = x in p",
        "specs/f.mtl:2:15: error: 'p' is a parameter, not a set; expected the name of a set\n"
        "    spec s = x in p\n"
        "                  ^",
        id="param_as_set",
    ),
]


@pytest.mark.parametrize(("source", "message"), ERRORS)
def test_error_messages(source, message):
    with pytest.raises(SpecSemanticError) as caught:
        parse_specs(source, "specs/f.mtl")
    assert str(caught.value) == message


def test_syntax_error_lists_param_among_declarations():
    with pytest.raises(SpecSyntaxError, match=r"a declaration \(const, let, param, set or spec\)"):
        parse_specs("spec a = x > 0 )")
    with pytest.raises(SpecSyntaxError, match="unexpected"):
        parse_specs("param p = 3\nspec a = x > p")


# ---------------------------------------------------------------------------- polarity

POLARITY = [
    ("x <= p", 1),
    ("x < p", 1),
    ("x >= p", -1),
    ("p > x", 1),
    ("gap >= p * 2", -1),
    ("gap >= -2 * p", 1),
    ("gap >= p / -4 + 1", 1),
    ("x - p <= 0", 1),
    ("!(x <= p)", -1),
    ("!!(x <= p)", 1),
    ("x <= p -> y > 0", -1),
    ("y > 0 -> x <= p", 1),
    ("x <= min(p, 3)", 1),
    ("x <= max(p, y) + exp(p) + sqrt(p)", 1),
    ("x <= 2 ^ p", 1),
    ("x <= 0.5 ^ p", -1),
    ("gap >= abs(v) * p", -1),
    ("gap >= max(v, 0) * p", -1),
    ("gap >= -abs(v) * p", 1),
    ("gap >= v ^ 2 * p", -1),
    ("F[0, p] (x > 0)", 1),
    ("G[0, p] (x > 0)", -1),
    ("G[p, 10] (x > 0)", 1),
    ("F[p, 10] (x > 0)", -1),
    ("O[0, p] (x > 0)", 1),
    ("H[0, p] (x > 0)", -1),
    ("(x > 0) U[0, p] (y > 0)", 1),
    ("(x > 0) U[p, 10] (y > 0)", -1),
    ("(x > 0) S[0, p] (y > 0)", 1),
    ("!F[0, p] (x > 0)", -1),
    ("F[0, 2 * p + 1] (x > 0)", 1),
    ("G (x <= p) & F[0, 5] (y < p)", 1),
    ("(x <= p) U (y <= p)", 1),
]


@pytest.mark.parametrize(("body", "sign"), POLARITY)
def test_polarity_table(body, sign):
    formula = spec(f"param p in [0, 10]\nspec s = {body}")
    assert polarities(formula) == {"p": sign}


@pytest.mark.parametrize(("body", "sign"), POLARITY)
def test_polarity_agrees_with_the_reference_engine(body, sign):
    """Robustness at every sample is monotone in p, in the stated sense (hand traces)."""
    formula = spec(f"param p in [0, 10]\nspec s = {body}")
    trace = Trace(
        np.arange(12) * 1.0,
        {
            "x": [0.5, 3, -1, 2, 7, 0, 4, 1, 2, 9, 0, 1],
            "y": [1, -2, 0, 3, 1, 2, -1, 0, 5, 1, 0, 2],
            "gap": [3, 4, 1, 0, 2, 8, 6, 3, 2, 1, 0, 4],
            "v": [-1, 2, 0, 1, 3, -2, 1, 0, 2, 1, 1, 0],
        },
    )
    previous = None
    for value in np.linspace(0.0, 10.0, 21):
        rho = reference.robustness_signal(bind(formula, {"p": value}), trace)
        if previous is not None:
            assert np.all(rho >= previous if sign > 0 else rho <= previous), value
        previous = rho


def test_a_param_that_cancels_out_has_no_polarity_to_violate():
    formula = spec("param p in [0, 10]\nspec s = x <= 0 * p")
    assert polarities(formula) == {"p": 1}


# ---------------------------------------------------------------------------- binding


def test_bind_folds_constants_and_resolves_intervals():
    formula = spec("param p in [0, 10]\nparam T in [0, 5]\nspec s = F[0, 2 * T] (x > p * 3)")
    assert bind(formula, {"p": 1.5, "T": 2.0}) == ast.Eventually(
        ast.Predicate(">", x, ast.Num(4.5)), ast.Interval(0.0, 4.0)
    )
    half = bind(formula, {"T": 1.0})
    assert half.interval == ast.Interval(0.0, 2.0)
    assert params_of(half) == {"p": P}


def test_bind_keeps_parameter_free_parts_and_sharing():
    formula = spec("param p in [0, 10]\nlet a = x <= p\nspec s = G (y > 0) & (a | F a)")
    bound = bind(formula, {"p": 2.0})
    assert bound.left is formula.left
    assert bound.right.left is bound.right.right.child


def test_bind_rejects_what_has_no_value():
    formula = spec("param p in [0, 10]\nspec s = F[0, p] (x > 0)")
    with pytest.raises(ParamError, match="finite value"):
        bind(formula, {"p": math.inf})
    formula = spec("param p in [0, 10]\nspec s = G[p, 10] (x > 0)")
    with pytest.raises(ParamError, match=r"with p = 11, the interval \[11, 10\] is empty"):
        bind(formula, {"p": 11.0})


# ---------------------------------------------------------------------------- printing

FILE = """\
# margins
const k = 2
param p in [0, 5 * k]   # threshold
param T in [0.5, 3]
let near = x <= p
spec s = G near & F[0, T] (y < k * p)
"""


def test_fmt_prints_param_declarations():
    module = parse_module(FILE)
    assert format_module(module) == (
        "# margins\n"
        "const k = 2\n"
        "param p in [0, 5 * k]  # threshold\n"
        "param T in [0.5, 3]\n"
        "let near = x <= p\n"
        "spec s = G near & F[0, T] (y < k * p)\n"
    )
    printed = format_module(module)
    assert parse_module(printed).declarations == module.declarations
    assert parse_specs(printed) == parse_specs(FILE)


def test_format_specs_declares_the_params():
    specs = parse_specs(FILE)
    text = format_specs(specs)
    assert text == (
        "param p in [0, 10]\nparam T in [0.5, 3]\nspec s = G (x <= p) & F[0, T] (y < 2 * p)\n"
    )
    assert parse_specs(text) == specs


def test_format_specs_refuses_one_name_for_two_ranges():
    specs = {
        "a": ast.Predicate("<=", x, ast.Param("p", 0.0, 1.0)),
        "b": ast.Predicate("<=", x, ast.Param("p", 0.0, 2.0)),
    }
    with pytest.raises(ValueError, match="two different ranges"):
        format_specs(specs)


_CONNECTIVES = (
    ast.Not,
    ast.And,
    ast.Or,
    ast.Implies,
    ast.Iff,
    *ast.WINDOW_OPERATORS,
    *ast.UNTIL_OPERATORS,
)


def _parametrize(node, draw, names):
    """Replace some constants of comparisons by fresh parameters, some upper bounds too.

    Only where robustness is monotone in the constant: an operand of ``<``, ``<=``, ``>``,
    ``>=`` outside ``<->``, and the finite upper bound of an interval. Each replacement is a
    new parameter, so no parameter can have mixed polarity.
    """

    def fresh(prefix, lo, hi):
        names.append(f"{prefix}{len(names)}")
        return ast.Param(names[-1], lo, hi)

    def walk(current, inside_iff):
        changes = {}
        if isinstance(current, ast.Predicate) and current.op != "==" and not inside_iff:
            for side in ("left", "right"):
                if isinstance(getattr(current, side), ast.Num) and draw(st.booleans()):
                    changes[side] = fresh("p", -5.0, 5.0)
        elif isinstance(current, _CONNECTIVES):
            below = inside_iff or isinstance(current, ast.Iff)
            for field in ("child", "left", "right"):
                if hasattr(current, field):
                    changes[field] = walk(getattr(current, field), below)
            interval = getattr(current, "interval", None)
            if (
                interval is not None
                and not inside_iff
                and math.isfinite(interval.hi)
                and interval.lo <= 10
                and draw(st.booleans())
            ):
                changes["interval"] = ast.ParamInterval(
                    ast.Num(interval.lo), fresh("T", 10.0, 20.0)
                )
        return dataclasses.replace(current, **changes) if changes else current

    return walk(node, False)


@st.composite
def parametric_formulas(draw):
    formula = _parametrize(draw(formulas), draw, [])
    if not params_of(formula):
        formula = ast.And(formula, ast.Predicate("<=", ast.Signal("x"), ast.Param("q", 0.0, 1.0)))
    polarities(formula)  # never mixed by construction
    return formula


@settings(max_examples=200, deadline=None)
@given(parametric_formulas())
def test_parse_of_format_is_identity_for_parametric_formulas(formula):
    text = format_formula(formula)
    params = {name: (p.lo, p.hi) for name, p in params_of(formula).items()}
    assert parse_formula(text, sets=sets_of(formula), params=params) == formula, text
    assert parse_specs(format_specs({"s": formula})) == {"s": formula}
    module = parse_module(format_specs({"s": formula}))
    assert parse_module(format_module(module)).declarations == module.declarations


def _without_sets(node):
    """Replace each set membership by a comparison of its first coordinate with 0."""
    if isinstance(node, ast.InSet):
        return ast.Predicate(">", node.args[0], ast.Num(0.0))
    changes = {
        field: _without_sets(getattr(node, field))
        for field in ("child", "left", "right")
        if isinstance(getattr(node, field, None), ast.FORMULA_TYPES)
    }
    return dataclasses.replace(node, **changes) if changes else node


@st.composite
def named_traces(draw):
    """A trace with every signal name of the formula strategies, small integer values."""
    n = draw(st.integers(1, 8))
    values = st.lists(st.integers(-3, 3).map(float), min_size=n, max_size=n)
    return Trace(np.arange(n) * 2.5, {name: draw(values) for name in SIGNAL_NAMES})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(parametric_formulas(), named_traces(), st.data())
def test_robustness_is_monotone_in_each_param_as_its_polarity_says(formula, trace, data):
    """The polarity rules, checked on random formulas with the reference engine."""
    formula = _without_sets(formula)  # sets are the set engine's business (test_sets.py)
    signs = polarities(formula)
    params = params_of(formula)
    middle = {name: (p.lo + p.hi) / 2 for name, p in params.items()}
    name = data.draw(st.sampled_from(sorted(params)))
    lo, hi = params[name].lo, params[name].hi
    first, second = sorted(
        data.draw(st.lists(st.sampled_from(np.linspace(lo, hi, 9)), min_size=2, max_size=2))
    )
    try:
        below, above = (
            reference.robustness_signal(bind(formula, {**middle, name: v}), trace)
            for v in (first, second)
        )
    except TraceError:
        reject()  # arithmetic with no value (sqrt of a negative number) on this trace
    assert np.all(above >= below if signs[name] > 0 else above <= below)
