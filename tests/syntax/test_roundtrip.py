"""Property: the printer's canonical text parses back to the identical formula."""

from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.syntax import ast, parse_formula, parse_specs
from mtlfalsify.syntax.printer import format_formula, format_specs

from .strategies import formulas_with_sets

SETTINGS = settings(max_examples=150, deadline=None)


def _nodes(node):
    yield node
    for child in ast.children(node):
        yield from _nodes(child)


@SETTINGS
@given(formulas_with_sets)
def test_parse_of_format_is_identity(example):
    formula, sets = example
    text = format_formula(formula)
    assert parse_formula(text, sets=sets) == formula, text


@SETTINGS
@given(formulas_with_sets)
def test_format_is_a_fixed_point(example):
    formula, sets = example
    text = format_formula(formula)
    assert format_formula(parse_formula(text, sets=sets)) == text


@SETTINGS
@given(formulas_with_sets)
def test_parsed_nodes_carry_spans(example):
    formula, sets = example
    for node in _nodes(parse_formula(format_formula(formula), sets=sets)):
        assert node.span is not None, node


@settings(max_examples=50, deadline=None)
@given(st.lists(formulas_with_sets, min_size=1, max_size=3))
def test_format_specs_round_trip(examples):
    # one shared set table: take the sets of the first example, keep formulas using them only
    sets = examples[0][1]
    specs = {
        f"spec_{i}": formula
        for i, (formula, own_sets) in enumerate(examples)
        if own_sets.items() <= sets.items()
        or not any(isinstance(node, ast.InSet) for node in _nodes(formula))
    }
    if specs:
        assert parse_specs(format_specs(specs)) == specs
