"""``set`` declarations -> checked convex regions (:class:`~ast.Box`, :class:`~ast.Ball`, ...).

The four constructors and their keyword arguments (all entries are constant number
expressions; ``inf``/``-inf`` only where they keep the set non-empty and the distance
defined)::

    box(lo=[l1, ..., lk], hi=[h1, ..., hk])      {x : lo <= x <= hi},  l_i <= h_i
    halfspace(a=[a1, ..., ak], b=c)              {x : a . x <= c},     a != 0, finite
    polytope(A=[[..], .., [..]], b=[b1, .., bm]) {x : A x <= b},       rows != 0, finite
    ball(center=[c1, ..., ck], radius=r)         {x : |x - c| <= r},   r >= 0, finite

A polytope is checked for emptiness with a feasibility linear program (scipy's HiGHS, whose
tolerance is about 1e-7), imported only when a file declares a polytope.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mtlfalsify.errors import did_you_mean
from mtlfalsify.syntax import ast
from mtlfalsify.syntax.module import Node, SetArg, SetDecl, Vector
from mtlfalsify.syntax.printer import format_number

if TYPE_CHECKING:
    from mtlfalsify.syntax.resolve import Resolver

__all__ = ["CONSTRUCTORS", "RegionBuilder", "dimension_of"]

#: Set constructors and their keyword arguments, in canonical order.
CONSTRUCTORS: dict[str, tuple[str, ...]] = {
    "box": ("lo", "hi"),
    "halfspace": ("a", "b"),
    "polytope": ("A", "b"),
    "ball": ("center", "radius"),
}


def dimension_of(region: ast.ConvexSet) -> int:
    """Return k, the number of coordinates of a point tested against ``region``."""
    if isinstance(region, ast.Box):
        return len(region.lo)
    if isinstance(region, ast.HalfSpace):
        return len(region.a)
    if isinstance(region, ast.Polytope):
        return len(region.A[0])
    return len(region.center)


class RegionBuilder:
    """Check one ``set`` declaration and build its region; errors go through ``resolver``."""

    def __init__(self, resolver: Resolver) -> None:
        self.resolver = resolver
        self.context = ""

    def build(self, decl: SetDecl) -> ast.ConvexSet:
        """Return the region declared by ``decl``.

        Raises:
            SpecSemanticError: Unknown constructor or argument, a missing or repeated
                argument, a vector where a number is needed (or the reverse), mismatched
                dimensions, or an empty or degenerate set.
        """
        error = self.resolver.error
        self.context = f"set '{decl.name}'"
        params = CONSTRUCTORS.get(decl.kind)
        if params is None:
            known = list(CONSTRUCTORS)
            raise error(
                f"unknown set kind '{decl.kind}'{did_you_mean(decl.kind, known)}",
                decl.kind_span,
                "box, halfspace, polytope or ball",
            )
        args: dict[str, SetArg] = {}
        for arg in decl.args:
            if arg.key not in params:
                raise error(
                    f"{decl.kind} has no argument '{arg.key}'{did_you_mean(arg.key, params)}",
                    arg.span,
                    f"{' and '.join(params)}",
                )
            if arg.key in args:
                raise error(f"argument '{arg.key}' is given twice", arg.span, "each once")
            args[arg.key] = arg
        for key in params:
            if key not in args:
                raise error(
                    f"{decl.kind} needs the argument '{key}'",
                    decl.kind_span,
                    f"{decl.kind}({', '.join(k + '=...' for k in params)})",
                )
        return getattr(self, f"_{decl.kind}")(args, decl)

    # ------------------------------------------------------------------ values
    def _number(self, node: Node | Vector) -> float:
        """A constant number entry (a vector here is an error)."""
        if isinstance(node, Vector):
            raise self.resolver.error("expected a number, not a vector", node.span, "a number")
        return self.resolver.constant(node, f"an entry of {self.context}")

    def _vector(self, arg: SetArg, *, finite: bool) -> tuple[float, ...]:
        """A non-empty vector of constant numbers, finite when ``finite``."""
        node = arg.value
        if not isinstance(node, Vector):
            raise self.resolver.error(
                f"'{arg.key}' must be a vector", node.span, "a vector such as [1, 2]"
            )
        if not node.items:
            raise self.resolver.error(f"'{arg.key}' is empty", node.span, "at least one entry")
        values = tuple(self._number(item) for item in node.items)
        if finite:
            for value, item in zip(values, node.items, strict=True):
                self._require_finite(value, item)
        return values

    def _scalar(self, arg: SetArg) -> float:
        """A finite constant number."""
        value = self._number(arg.value)
        self._require_finite(value, arg.value)
        return value

    def _require_finite(self, value: float, node: Node | Vector) -> None:
        if not math.isfinite(value):
            raise self.resolver.error(
                f"this entry of {self.context} must be finite", node.span, "a finite number"
            )

    def _same_length(
        self, values: tuple, expected: int, node: Node | Vector, what: str, other: str
    ) -> None:
        """Require ``len(values) == expected``: ``what`` must match ``other`` (for the message)."""
        if len(values) != expected:
            entries = "entry" if len(values) == 1 else "entries"
            raise self.resolver.error(
                f"{what} has {len(values)} {entries}, but {other} has {expected}",
                node.span,
                f"{expected} entries",
            )

    # ------------------------------------------------------------------ constructors
    def _box(self, args: dict[str, SetArg], decl: SetDecl) -> ast.Box:
        lo = self._vector(args["lo"], finite=False)
        hi = self._vector(args["hi"], finite=False)
        self._same_length(hi, len(lo), args["hi"].value, "'hi'", "'lo'")
        for i, (low, high) in enumerate(zip(lo, hi, strict=True)):
            entry = args["lo"].value.items[i]  # type: ignore[union-attr]
            if low > high:
                raise self.resolver.error(
                    f"box is empty: lo[{i}] = {format_number(low)} "
                    f"exceeds hi[{i}] = {format_number(high)}",
                    entry.span,
                    "lo <= hi in every coordinate",
                )
            if low == math.inf or high == -math.inf:
                raise self.resolver.error(
                    f"box is empty: coordinate {i} is bounded by an infinite value on the "
                    "wrong side",
                    entry.span,
                    "lo < inf and hi > -inf",
                )
        return ast.Box(lo, hi)

    def _halfspace(self, args: dict[str, SetArg], decl: SetDecl) -> ast.HalfSpace:
        a = self._vector(args["a"], finite=True)
        if not any(a):
            raise self.resolver.error(
                "halfspace normal 'a' is zero", args["a"].value.span, "a non-zero vector"
            )
        return ast.HalfSpace(a, self._scalar(args["b"]))

    def _polytope(self, args: dict[str, SetArg], decl: SetDecl) -> ast.Polytope:
        matrix = args["A"].value
        if not isinstance(matrix, Vector) or not matrix.items:
            raise self.resolver.error(
                "'A' must be a non-empty matrix", matrix.span, "rows such as [[1, 0], [0, 1]]"
            )
        rows = []
        for item in matrix.items:
            row = self._vector(SetArg("A", item, item.span), finite=True)
            if rows:
                self._same_length(row, len(rows[0]), item, f"row {len(rows) + 1} of 'A'", "row 1")
            if not any(row):
                raise self.resolver.error("a row of 'A' is zero", item.span, "non-zero rows")
            rows.append(row)
        b = self._vector(args["b"], finite=True)
        self._same_length(b, len(rows), args["b"].value, "'b'", "'A' (rows)")
        if not _feasible(rows, b):
            raise self.resolver.error(
                "polytope is empty: no point satisfies A x <= b",
                decl.kind_span,
                "inequalities with a common solution",
            )
        return ast.Polytope(tuple(rows), b)

    def _ball(self, args: dict[str, SetArg], decl: SetDecl) -> ast.Ball:
        center = self._vector(args["center"], finite=True)
        radius = self._scalar(args["radius"])
        if radius < 0:
            raise self.resolver.error(
                f"ball radius {format_number(radius)} is negative",
                args["radius"].value.span,
                "radius >= 0",
            )
        return ast.Ball(center, radius)


def _feasible(rows: list[tuple[float, ...]], b: tuple[float, ...]) -> bool:
    """Whether some x satisfies ``A x <= b``: the LP ``min 0 s.t. A x <= b`` is feasible."""
    from scipy.optimize import linprog  # lazy: only polytopes need it (~0.3 s to import)

    dim = len(rows[0])
    result = linprog(c=[0.0] * dim, A_ub=rows, b_ub=b, bounds=[(None, None)] * dim, method="highs")
    return result.status != 2  # 2: infeasible; 0 (solved) and 3 (unbounded) have points
