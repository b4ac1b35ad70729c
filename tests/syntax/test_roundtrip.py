"""Property: the printer's canonical text parses back to the identical formula."""

from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.syntax import ast, parse_formula, parse_specs
from mtlfalsify.syntax.printer import format_formula, format_specs

from .strategies import formulas, sets_of


def _nodes(node):
    yield node
    for child in ast.children(node):
        yield from _nodes(child)


@settings(max_examples=300, deadline=None)
@given(formulas)
def test_parse_of_format_is_identity(formula):
    text = format_formula(formula)
    parsed = parse_formula(text, sets=sets_of(formula))
    assert parsed == formula, text
    # the text is a fixed point of the printer
    assert format_formula(parsed) == text
    # every parsed node knows where it came from
    for node in _nodes(parsed):
        assert node.span is not None, node


@settings(max_examples=50, deadline=None)
@given(st.lists(formulas, min_size=1, max_size=3))
def test_format_specs_round_trip(formula_list):
    specs = {f"spec_{i}": formula for i, formula in enumerate(formula_list)}
    assert parse_specs(format_specs(specs)) == specs
