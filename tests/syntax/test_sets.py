"""Set declarations and membership predicates (issue 3's set syntax)."""

import math
import re

import pytest

from mtlfalsify.errors import SpecSemanticError
from mtlfalsify.syntax import ast, parse_formula, parse_specs

x, y = ast.Signal("x"), ast.Signal("y")


def region(declaration):
    """The region of ``set r = <declaration>``, tested by a membership of its dimension."""
    for dim in (1, 2, 3):
        args = ", ".join(["x", "y", "z"][:dim])
        tested = f"({args})" if dim > 1 else args
        try:
            spec = parse_specs(f"set r = {declaration}\nspec s = {tested} in r")["s"]
        except SpecSemanticError as error:
            if "dimension" in error.message:
                continue
            raise
        return spec.region
    raise AssertionError("no dimension fits")


@pytest.mark.parametrize(
    ("declaration", "expected"),
    [
        ("box(lo=[-inf, 0], hi=[inf, 2])", ast.Box((-math.inf, 0.0), (math.inf, 2.0))),
        ("box(hi=[1], lo=[1])", ast.Box((1.0,), (1.0,))),
        ("box(lo=[0, 0, 0,], hi=[1, 2, 3],)", ast.Box((0.0, 0.0, 0.0), (1.0, 2.0, 3.0))),
        ("halfspace(a=[1, -2], b=3)", ast.HalfSpace((1.0, -2.0), 3.0)),
        (
            "polytope(A=[[1, 0], [0, 1], [-1, -1]], b=[1, 1, 0])",
            ast.Polytope(((1.0, 0.0), (0.0, 1.0), (-1.0, -1.0)), (1.0, 1.0, 0.0)),
        ),
        ("ball(center=[0, 1, 2], radius=0)", ast.Ball((0.0, 1.0, 2.0), 0.0)),
        # a single point and an unbounded polytope are not empty
        ("polytope(A=[[1], [-1]], b=[2, -2])", ast.Polytope(((1.0,), (-1.0,)), (2.0, -2.0))),
        ("polytope(A=[[1, 1]], b=[0])", ast.Polytope(((1.0, 1.0),), (0.0,))),
        ("ball(center=[2^-1], radius=sqrt(4))", ast.Ball((0.5,), 2.0)),
    ],
)
def test_constructors(declaration, expected):
    assert region(declaration) == expected


def test_entries_may_use_constants():
    specs = parse_specs(
        "const d = 0.3\nconst r = 2 * d\n"
        "set near = ball(center=[0, -d], radius=r)\n"
        "spec s = G ((x, y) not in near)"
    )
    assert specs["s"] == ast.Always(
        ast.InSet((x, y), "near", ast.Ball((0.0, -0.3), 0.6), negated=True)
    )


def test_membership_arguments_are_expressions_and_lets():
    specs = parse_specs(
        "set u = box(lo=[0, 0], hi=[1, 1])\n"
        "set v = halfspace(a=[1], b=0)\n"
        "let d = x - y\n"
        "spec s = (d, 2 * y + 1) in u\n"
        "spec w = -d in v\n"
    )
    d = ast.BinOp("-", x, y)
    assert specs["s"].args == (d, ast.BinOp("+", ast.BinOp("*", ast.Num(2.0), y), ast.Num(1.0)))
    assert specs["w"] == ast.InSet((ast.Neg(d),), "v", ast.HalfSpace((1.0,), 0.0))


def test_membership_binds_like_a_comparison():
    sets = {"u": ast.Ball((0.0,), 1.0)}
    inside = ast.InSet((x,), "u", sets["u"])
    assert parse_formula("!x in u", sets=sets) == ast.Not(inside)
    assert parse_formula("x + 1 in u", sets=sets).args == (ast.BinOp("+", x, ast.Num(1.0)),)
    assert parse_formula("x in u & x not in u", sets=sets) == ast.And(
        inside, ast.InSet((x,), "u", sets["u"], negated=True)
    )


def test_parse_formula_resolves_given_sets():
    box = ast.Box((0.0,), (1.0,))
    assert parse_formula("G (x in b)", sets={"b": box}) == ast.Always(ast.InSet((x,), "b", box))
    with pytest.raises(SpecSemanticError, match="unknown set 'gaol'; did you mean 'goal'"):
        parse_formula("x in gaol", sets={"goal": box})


@pytest.mark.parametrize(
    ("declaration", "message"),
    [
        ("box(lo=[inf], hi=[inf])", "coordinate 0 is bounded by an infinite value"),
        ("box(lo=[-inf], hi=[-inf])", "coordinate 0 is bounded by an infinite value"),
        ("box(lo=[0], hi=[-inf])", "lo[0] = 0 exceeds hi[0] = -inf"),
        ("ball(center=[0], radius=inf)", "must be finite"),
        ("ball(center=[inf], radius=1)", "must be finite"),
        ("halfspace(a=[1], b=inf)", "must be finite"),
        ("polytope(A=[[1, 0]], b=[1, 2])", "'b' has 2 entries, but 'A' (rows) has 1"),
        ("polytope(A=[[1, 0], [0, 0]], b=[1, 2])", "a row of 'A' is zero"),
        ("polytope(A=[1, 0], b=[1])", "'A' must be a vector"),
        ("polytope(A=[], b=[1])", "'A' must be a non-empty matrix"),
        ("box(lo=[0], lo=[1], hi=[2])", "argument 'lo' is given twice"),
        ("ball(center=[0], radius=[1])", "expected a number, not a vector"),
        ("box(lo=[], hi=[])", "'lo' is empty"),
        ("box(lo=[[0]], hi=[1])", "expected a number, not a vector"),
        ("ball(center=[0], radius=(1 > 0))", "must be a number, not a formula"),
        ("ball(center=[0], radius=1/0)", "divides by zero"),
        ("polytope(A=[[1, 0], [-1, 0]], b=[0, -1])", "polytope is empty"),
    ],
)
def test_bad_sets(declaration, message):
    with pytest.raises(SpecSemanticError, match=re.escape(message)):
        parse_specs(f"set r = {declaration}\nspec s = x in r")


def test_set_names_share_the_namespace_of_consts_and_lets():
    with pytest.raises(SpecSemanticError, match="'u' is already defined on line 1"):
        parse_specs("const u = 1\nset u = ball(center=[0], radius=1)\nspec s = x in u")


def test_a_set_is_not_a_formula():
    with pytest.raises(SpecSemanticError, match="'u' is a set; test membership"):
        parse_specs("set u = ball(center=[0], radius=1)\nspec s = G u")
