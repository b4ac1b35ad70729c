"""Property: the printer's canonical text parses back to the identical formula."""

from hypothesis import given, settings
from hypothesis import strategies as st

from mtlfalsify.syntax import ast, parse_formula, parse_specs
from mtlfalsify.syntax.parser import parse_module
from mtlfalsify.syntax.printer import format_formula, format_module, format_specs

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


@st.composite
def spec_files(draw):
    """A .mtl file: sets and specs, with random line breaks, comments and blank lines."""
    specs = {f"s{i}": f for i, f in enumerate(draw(st.lists(formulas, min_size=1, max_size=3)))}
    lines = []
    for number, line in enumerate(format_specs(specs).splitlines()):
        words = line.split(" ")
        # break the declaration over several lines at some spaces
        breaks = draw(st.sets(st.integers(1, max(1, len(words) - 1)), max_size=2))
        pieces = [w if i not in breaks else "\n    " + w for i, w in enumerate(words)]
        if draw(st.booleans()):
            lines.append(f"# before {number}")
        if draw(st.booleans()):
            lines.append("")
        text = " ".join(pieces)
        if draw(st.booleans()):
            text += f"  # after {number}"
        lines.append(text)
    return "\n".join(lines) + "\n", specs


@settings(max_examples=60, deadline=None)
@given(spec_files())
def test_format_module_round_trip_on_generated_files(example):
    text, specs = example
    module = parse_module(text)
    printed = format_module(module)
    assert parse_specs(printed) == parse_specs(text) == specs
    again = parse_module(printed)
    assert again.declarations == module.declarations
    assert [c.text for c in again.comments] == [c.text for c in module.comments]
    assert format_module(again) == printed
