"""Canonical text of formulas and modules: ``parse_formula(format_formula(f)) == f``.

The canonical form:

* symbols, not words (``!  &  |  ->  <->  G  F  U  H  O  S``), one space around binary
  operators except ``^`` (``x^2``);
* the fewest parentheses the precedence table allows (``a & b | c``, ``a -> b -> c``), plus
  parentheses around a comparison or membership that is the operand of ``!`` or of a
  temporal operator, for the reader's sake (``G (x > 0)``, ``!(gap <= 0)``, and
  ``(x > 0) U[0, 5] (y > 0)``), and around a negation under a negation (``-(-x)``);
* numbers as integers when they are whole and below 1e16 (``10``), else Python's shortest
  round-tripping ``repr`` (``0.1``, ``1e-05``); ``inf``; a negative number is a minus sign
  and its magnitude (``-3``), which the parser folds back into the same ``Num(-3.0)``;
* an interval only when it is not ``[0, inf]``: ``G[0, 20]``.

Printing is iterative and lays out each distinct node once, so neither the nesting depth
nor the sharing that ``let`` inlining creates can make it fail or take exponential time.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

from mtlfalsify.syntax import ast
from mtlfalsify.syntax.module import (
    BareFormula,
    CallExpr,
    Comment,
    ConstDecl,
    Declaration,
    IntervalExpr,
    LetDecl,
    Membership,
    Module,
    Name,
    Node,
    Number,
    Operation,
    ParamDecl,
    SetDecl,
    SpecDecl,
    Truth,
    TupleExpr,
    Vector,
)

__all__ = [
    "DISPLAY_LIMIT",
    "format_formula",
    "format_formulas",
    "format_module",
    "format_number",
    "format_specs",
]

#: Precedence levels, lowest binding first; see docs/language.md.
_LEVEL = {
    "<->": 1,
    "->": 2,
    "|": 3,
    "&": 4,
    "U": 5,
    "S": 5,
    **dict.fromkeys(("!", "G", "F", "H", "O"), 6),
    **dict.fromkeys(ast.COMPARISONS, 7),
    "+": 8,
    "-": 8,
    "*": 9,
    "/": 9,
    "neg": 10,
    "^": 11,
}
_COMPARISON_LEVEL = 7
_NEG_LEVEL = 10
_ATOM_LEVEL = 12
_RIGHT_ASSOCIATIVE = frozenset({"->", "U", "S"})
_TIGHT = frozenset({"^"})

_FORMULA_OPS = {ast.Iff: "<->", ast.Implies: "->", ast.Or: "|", ast.And: "&"}
_TEMPORAL_OPS = {
    ast.Always: "G",
    ast.Eventually: "F",
    ast.Historically: "H",
    ast.Once: "O",
    ast.Until: "U",
    ast.Since: "S",
}
_SAMPLE_NAMES = {kind: name for name, kind in ast.SAMPLE_OPERATORS.items()}
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def format_number(value: float) -> str:
    """Write a float so that it parses back to the identical float.

    Whole numbers below 1e16 print as integers (``10``), infinities as ``inf``/``-inf``,
    everything else as Python's shortest round-tripping ``repr``.

    Raises:
        ValueError: For NaN, which the language cannot write.
    """
    value = float(value)  # nodes built in Python may hold ints (Interval(0, 2))
    if math.isnan(value):
        raise ValueError("NaN cannot be written in the spec language")
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value.is_integer() and abs(value) < 1e16:
        return str(int(value)) if value or math.copysign(1, value) > 0 else "-0"
    return repr(value)


# --------------------------------------------------------------------------- surface -> text


def _level(node: Node) -> int:
    """Precedence level of a surface node (atoms bind tightest)."""
    if isinstance(node, Operation):
        return _LEVEL[node.op]
    if isinstance(node, Membership):
        return _COMPARISON_LEVEL
    return _ATOM_LEVEL


#: A piece of a node's text: literal text, or a child node whose text goes there.
Piece = str | Node | Vector


def _wrap(node: Node, parenthesize: bool) -> list[Piece]:
    return ["(", node, ")"] if parenthesize else [node]


def _interval_pieces(interval: IntervalExpr | None) -> list[Piece]:
    """``[lo, hi]``, or nothing for an omitted or written-out ``[0, inf]``."""
    if interval is None:
        return []
    lo, hi = interval.lo, interval.hi
    if isinstance(lo, Number) and isinstance(hi, Number) and lo.value == 0 and hi.value == math.inf:
        return []
    return ["[", lo, ", ", hi, "]"]


def _operation_pieces(node: Operation) -> list[Piece]:
    """Text of an operator node with the fewest parentheses that keep its structure."""
    level = _LEVEL[node.op]
    if node.op == "neg":
        (operand,) = node.operands
        nested = isinstance(operand, Operation) and operand.op == "neg"
        return ["-", *_wrap(operand, _level(operand) < _NEG_LEVEL or nested)]
    if len(node.operands) == 1:  # ! G F H O: operand is a prefix formula or a comparison
        (operand,) = node.operands
        inner = _level(operand)
        text = _wrap(operand, inner < level or inner == _COMPARISON_LEVEL)
        if node.op == "!":
            return ["!", *text]
        return [node.op, *_interval_pieces(node.interval), " ", *text]
    left, right = node.operands
    if node.op == "^":  # atom ^ factor
        left_parens = _level(left) < _ATOM_LEVEL
        right_parens = _level(right) < _NEG_LEVEL
    elif level == _COMPARISON_LEVEL:
        left_parens = _level(left) <= level
        right_parens = _level(right) <= level
    else:
        right_assoc = node.op in _RIGHT_ASSOCIATIVE
        left_parens = _level(left) < level or (_level(left) == level and right_assoc)
        right_parens = _level(right) < level or (_level(right) == level and not right_assoc)
        if node.op in ("U", "S"):  # readability: (x > 0) U (y > 0)
            left_parens |= _level(left) == _COMPARISON_LEVEL
            right_parens |= _level(right) == _COMPARISON_LEVEL
    separator = "" if node.op in _TIGHT else " "
    return [
        *_wrap(left, left_parens),
        separator + node.op,
        *_interval_pieces(node.interval),
        separator,
        *_wrap(right, right_parens),
    ]


def _separated(items: tuple[Node | Vector, ...]) -> list[Piece]:
    """``a, b, c`` as pieces."""
    pieces: list[Piece] = []
    for i, item in enumerate(items):
        pieces += [", ", item] if i else [item]
    return pieces


def _pieces(node: Node | Vector) -> list[Piece]:
    """The canonical text of one surface node, with its children's texts left as nodes."""
    if isinstance(node, Number):
        return [format_number(node.value)]
    if isinstance(node, Truth):
        return ["true" if node.value else "false"]
    if isinstance(node, Name):
        return [node.name]
    if isinstance(node, CallExpr):
        return [f"{node.func}(", *_separated(node.args), ")"]
    if isinstance(node, TupleExpr):
        return ["(", *_separated(node.items), ")"]
    if isinstance(node, Vector):
        return ["[", *_separated(node.items), "]"]
    if isinstance(node, Membership):
        if len(node.items) == 1:
            items = _wrap(node.items[0], _level(node.items[0]) <= _COMPARISON_LEVEL)
        else:
            items = ["(", *_separated(node.items), ")"]
        return [*items, f" {'not in' if node.negated else 'in'} {node.set_name}"]
    return _operation_pieces(node)


#: Where :func:`format_formula` cuts a text when asked to (``Spec.text``, explanations).
DISPLAY_LIMIT = 100_000
_CUT = " ..."


def _text(
    root: Node | Vector, limit: int | None = None, layout: dict[int, list[Piece]] | None = None
) -> str:
    """Canonical text of a surface node (a tree or a DAG), iteratively.

    Each distinct node is laid out once (``layout`` keeps the pieces by node across calls),
    so the work is linear in the DAG plus the output. With ``limit``, a text longer than
    ``limit`` characters is cut there and ends in ``" ..."``: only what is printed is
    visited, so a DAG whose unfolded text would be astronomically long prints at once.
    """
    layout = {} if layout is None else layout

    def pieces_of(node: Node | Vector) -> list[Piece]:
        pieces = layout.get(id(node))
        if pieces is None:
            pieces = layout[id(node)] = _pieces(node)
        return pieces

    if limit is None:

        def joined(node: Node | Vector, texts: list[str]) -> str:
            below = iter(texts)
            return "".join(p if isinstance(p, str) else next(below) for p in layout[id(node)])

        def children_of(node: Node | Vector) -> list[Node | Vector]:
            return [piece for piece in pieces_of(node) if not isinstance(piece, str)]

        return ast.fold(root, children_of, joined)
    out: list[str] = []
    budget = limit
    pending: list[Piece] = [root]
    while pending:
        piece = pending.pop()
        if not isinstance(piece, str):
            pending.extend(reversed(pieces_of(piece)))
        elif len(piece) > budget:
            return "".join(out) + piece[:budget] + _CUT
        else:
            out.append(piece)
            budget -= len(piece)
    return "".join(out)


# --------------------------------------------------------------------------- AST -> surface


def _check_name(name: str, what: str) -> str:
    """Return ``name`` if the language can write it, else raise ValueError."""
    from mtlfalsify.syntax.parser import keywords

    if not _IDENTIFIER.match(name) or name in keywords():
        raise ValueError(f"{what} {name!r} cannot be written in the spec language")
    return name


def _number_node(value: float) -> Node:
    """The surface node of a number: a negative one is a minus applied to its magnitude."""
    if value < 0 or (value == 0 and math.copysign(1, value) < 0):
        return Operation("neg", (Number(-value),))
    return Number(value)


def _interval_node(interval: ast.Interval | ast.ParamInterval) -> IntervalExpr | None:
    if isinstance(interval, ast.ParamInterval):  # bounds over parameters: [0, p]
        return IntervalExpr(_surface_of(interval.lo), _surface_of(interval.hi))
    if interval.is_unbounded:
        return None
    return IntervalExpr(_number_node(interval.lo), _number_node(interval.hi))


def _surface_node(node: ast.Formula | ast.Expr, below: list[Node]) -> Node:
    """The surface node of one resolved node, given the surface nodes of its children."""
    if isinstance(node, ast.Num):
        return _number_node(node.value)
    if isinstance(node, ast.Signal):
        return Name(_check_name(node.name, "signal name"))
    if isinstance(node, ast.Param):
        return Name(_check_name(node.name, "parameter name"))
    if isinstance(node, ast.Neg):
        return Operation("neg", tuple(below))
    if isinstance(node, (ast.BinOp, ast.Predicate)):
        return Operation(node.op, tuple(below))
    if isinstance(node, ast.Call):
        return CallExpr(node.func, tuple(below))
    if isinstance(node, ast.Const):
        return Truth(node.value)
    if isinstance(node, ast.InSet):
        return Membership(tuple(below), _check_name(node.set_name, "set name"), node.negated)
    if isinstance(node, ast.Not):
        return Operation("!", tuple(below))
    if isinstance(node, tuple(_SAMPLE_NAMES)):
        return CallExpr(_SAMPLE_NAMES[type(node)], tuple(below))
    if isinstance(node, tuple(_FORMULA_OPS)):
        return Operation(_FORMULA_OPS[type(node)], tuple(below))
    if isinstance(node, (*ast.UNTIL_OPERATORS, *ast.WINDOW_OPERATORS)):
        return Operation(_TEMPORAL_OPS[type(node)], tuple(below), _interval_node(node.interval))
    raise TypeError(f"not an AST node: {node!r}")


def _surface_of(node: ast.Formula | ast.Expr, memo: dict[int, Node] | None = None) -> Node:
    """Convert a resolved AST node to the surface node the parser would build for its text.

    Shared sub-formulas (inlined ``let`` definitions) stay shared: linear in the DAG;
    ``memo`` keeps the conversions across calls on nodes of one DAG.
    """
    return ast.fold(node, ast.children, _surface_node, memo)


def format_formula(formula: ast.Formula | ast.Expr, *, max_length: int | None = None) -> str:
    """Return the canonical text of a resolved formula (or expression).

    ``parse_formula(format_formula(f)) == f`` for every resolved formula ``f`` whose
    signal and set names are identifiers that are not keywords (sets must be passed to
    ``parse_formula(..., sets=...)``, or use :func:`format_specs`).

    Args:
        formula: The resolved formula.
        max_length: Cut a longer text after this many characters and end it in ``" ..."``
            (for display: ``let`` definitions are inlined, so a file of 30 lines can define
            a formula whose text has billions of characters). None prints it all.

    Raises:
        ValueError: A name the language cannot write, or a NaN constant.
    """
    (text,) = format_formulas([formula], max_length=max_length)
    return text


def format_formulas(
    formulas: Sequence[ast.Formula | ast.Expr], *, max_length: int | None = None
) -> list[str]:
    """Return :func:`format_formula` of each formula, sharing the work on shared nodes.

    For the sub-formulas of one formula (the steps of an explanation) the layout is done
    once for all, so each text costs only its own (cut) length.

    Raises:
        ValueError: A name the language cannot write, or a NaN constant.
    """
    surface: dict[int, Node] = {}
    layout: dict[int, list[Piece]] = {}
    return [_text(_surface_of(f, surface), max_length, layout) for f in formulas]


def _region_text(region: ast.ConvexSet) -> str:
    """``box(lo=[..], hi=[..])`` and the like, the declaration syntax of a region."""

    def vector(values: tuple[float, ...]) -> str:
        return f"[{', '.join(format_number(v) for v in values)}]"

    if isinstance(region, ast.Box):
        return f"box(lo={vector(region.lo)}, hi={vector(region.hi)})"
    if isinstance(region, ast.HalfSpace):
        return f"halfspace(a={vector(region.a)}, b={format_number(region.b)})"
    if isinstance(region, ast.Polytope):
        rows = ", ".join(vector(row) for row in region.A)
        return f"polytope(A=[{rows}], b={vector(region.b)})"
    return f"ball(center={vector(region.center)}, radius={format_number(region.radius)})"


def _collect_params(node: ast.Formula | ast.Expr, params: dict[str, ast.Param]) -> None:
    """Add the parameters of ``node`` (interval bounds included) to ``params`` by name."""

    def children_of(current: ast.Formula | ast.Expr) -> tuple[ast.Formula | ast.Expr, ...]:
        interval = getattr(current, "interval", None)
        extra = (interval.lo, interval.hi) if isinstance(interval, ast.ParamInterval) else ()
        return (*extra, *ast.children(current))  # text order: G[0, p] (x <= q)

    def collect(current: ast.Formula | ast.Expr, _below: list[None]) -> None:
        if isinstance(current, ast.Param) and params.setdefault(current.name, current) != current:
            raise ValueError(f"parameter name {current.name!r} names two different ranges")

    ast.fold(node, children_of, collect)


def format_specs(specs: Mapping[str, ast.Formula]) -> str:
    """Return a ``.mtl`` file that declares every set and parameter used, then the specs.

    ``parse_specs(format_specs(d)) == d`` for resolved (or parametric) specs ``d``.

    Raises:
        ValueError: Two different regions under one set name (or ranges under one
            parameter name), or an unwritable name.
    """
    regions: dict[str, ast.ConvexSet] = {}
    params: dict[str, ast.Param] = {}

    def collect(node: ast.Formula | ast.Expr, _below: list[None]) -> None:
        if (
            isinstance(node, ast.InSet)
            and regions.setdefault(node.set_name, node.region) != node.region
        ):
            raise ValueError(f"set name {node.set_name!r} names two different regions")

    for formula in specs.values():
        ast.fold(formula, ast.children, collect)
        _collect_params(formula, params)
    lines = [f"set {_check_name(n, 'set name')} = {_region_text(r)}" for n, r in regions.items()]
    lines += [
        f"param {_check_name(name, 'parameter name')} in "
        f"[{_text(_number_node(p.lo))}, {_text(_number_node(p.hi))}]"
        for name, p in params.items()
    ]
    lines += [
        f"spec {_check_name(name, 'spec name')} = {format_formula(f)}" for name, f in specs.items()
    ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- modules


def _declaration_text(decl: Declaration) -> str:
    if isinstance(decl, ConstDecl):
        return f"const {decl.name} = {_text(decl.value)}"
    if isinstance(decl, LetDecl):
        return f"let {decl.name} = {_text(decl.value)}"
    if isinstance(decl, SpecDecl):
        return f"spec {decl.name} = {_text(decl.formula)}"
    if isinstance(decl, ParamDecl):
        return f"param {decl.name} in [{_text(decl.range.lo)}, {_text(decl.range.hi)}]"
    if isinstance(decl, SetDecl):
        args = ", ".join(f"{arg.key}={_text(arg.value)}" for arg in decl.args)
        return f"set {decl.name} = {decl.kind}({args})"
    assert isinstance(decl, BareFormula)
    return _text(decl.formula)


def format_module(module: Module) -> str:
    """Return the canonical text of a whole file, one declaration per line.

    Comments are kept: a comment on the last line of a declaration stays at the end of its
    line, any other comment goes on its own line before the next declaration (or at the end
    of the file). A run of blank lines in the source becomes one blank line.
    """
    # (source line, text) items in source order; a blank line marks a gap between them
    items: list[tuple[int, int, str]] = []  # (first line, last line, text)
    spans = [decl.span for decl in module.declarations]
    trailing: dict[int, list[Comment]] = {}
    loose: list[Comment] = []
    for comment in module.comments:
        ending_here = [i for i, span in enumerate(spans) if span and span.end_line == comment.line]
        if ending_here:
            trailing.setdefault(ending_here[-1], []).append(comment)
        else:
            loose.append(comment)
    items += [(c.line, c.line, c.text) for c in loose]
    for i, (decl, span) in enumerate(zip(module.declarations, spans, strict=True)):
        text = _declaration_text(decl)
        for comment in trailing.get(i, []):
            text += f"  {comment.text}"
        first, last = (span.line, span.end_line or span.line) if span else (0, 0)
        items.append((first, last, text))
    items.sort(key=lambda item: item[0])
    lines: list[str] = []
    previous_last: int | None = None
    for first, last, text in items:
        if previous_last is not None and first > previous_last + 1:
            lines.append("")
        lines.append(text)
        previous_last = max(last, previous_last or 0)
    return "\n".join(lines) + "\n" if lines else ""
