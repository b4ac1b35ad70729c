"""Verdicts of specs on a trace, and their text and JSON renderings (``mtlfalsify check``).

The JSON document (schema version 1) is strict JSON: infinite robustness (a formula such as
``G[0, 1] true`` has robustness +inf) is written as the strings ``"inf"``/``"-inf"``, and
:func:`json.dumps` runs with ``allow_nan=False`` so a stray NaN fails loudly instead of writing
``NaN``, which JSON parsers reject::

    {"schema_version": 1, "trace": "run.csv", "spec_file": "ba.mtl", "until": "strict",
     "results": [{"name": "safety", "formula": "G (...)", "robustness": 3.2,
                  "satisfied": true, "first_violation_time": null}]}

With ``--explain`` every result also has an ``"explanation"`` object (null when satisfied).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from mtlfalsify.semantics.explain import Explanation
from mtlfalsify.spec import Spec
from mtlfalsify.trace import Trace

#: Version of the JSON document written by :func:`to_json`; bumped on incompatible changes.
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class SpecResult:
    """The verdict of one spec on one trace.

    Attributes:
        name: The spec's name.
        formula: The spec's formula in canonical text.
        robustness: rho(phi, 0), the robustness at the first sample (may be +-inf).
        satisfied: The Boolean verdict at the first sample.
        first_violation_time: When the violated spec fails (Spec.first_violation_time), or None.
        explanation: The :class:`~mtlfalsify.semantics.explain.Explanation` of the verdict
            (``Spec.explain``: first violation, critical witness, chain) when asked for and
            violated, else None.
    """

    name: str
    formula: str
    robustness: float
    satisfied: bool
    first_violation_time: float | None
    explanation: Explanation | None = None


def evaluate(spec: Spec, trace: Trace, *, explain: bool = False) -> SpecResult:
    """Evaluate ``spec`` on an unbatched ``trace``; explain the verdict if asked and violated."""
    satisfied = spec.satisfied(trace)
    return SpecResult(
        name=spec.name,
        formula=spec.text,
        robustness=spec.robustness(trace),
        satisfied=satisfied,
        first_violation_time=spec.first_violation_time(trace),
        explanation=spec.explain(trace) if explain and not satisfied else None,
    )


def exit_code(results: Sequence[SpecResult]) -> int:
    """0 when every spec is satisfied, else 1 (the CLI's exit-code convention)."""
    return 0 if all(result.satisfied for result in results) else 1


# ----------------------------------------------------------------------------- JSON


def json_value(value: Any) -> Any:
    """Convert to strict-JSON-ready data: +inf -> ``"inf"``, -inf -> ``"-inf"``.

    Dataclasses become objects (their fields in order), tuples and arrays lists, numpy scalars
    Python numbers. NaN is left as it is, so that ``json.dumps(..., allow_nan=False)`` refuses
    it: no robustness is NaN, and one would be a bug to report, not a value to print.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: json_value(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(key): json_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_value(item) for item in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return json_value(value.tolist())
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)  # AST nodes and other objects: their text


def to_json(
    results: Sequence[SpecResult],
    *,
    trace_path: str | None,
    spec_path: str,
    until: str,
    explain: bool = False,
) -> str:
    """Render the results as the schema-1 JSON document (one line, strict JSON)."""
    records = []
    for result in results:
        record = {
            "name": result.name,
            "formula": result.formula,
            "robustness": json_value(result.robustness),
            "satisfied": result.satisfied,
            "first_violation_time": json_value(result.first_violation_time),
        }
        if explain:
            record["explanation"] = json_value(result.explanation)
        records.append(record)
    document = {
        "schema_version": SCHEMA_VERSION,
        "trace": trace_path,
        "spec_file": spec_path,
        "until": until,
        "results": records,
    }
    return json.dumps(document, allow_nan=False)


# ----------------------------------------------------------------------------- text


def format_number(value: float | None) -> str:
    """Six significant digits, ``inf``/``-inf`` for infinities, ``-`` for None."""
    if value is None:
        return "-"
    return f"{value:.6g}"


def to_text(results: Sequence[SpecResult], *, trace: Trace, spec_path: str, until: str) -> str:
    """Render the results as an aligned table, one spec per row, with a heading line."""
    span = f"t = {format_number(trace.times[0])} .. {format_number(trace.times[-1])}"
    lines = [
        f"trace {trace.path or '<trace>'}: {len(trace)} samples, {span}; "
        f"spec file {spec_path} (until: {until})",
        "",
    ]
    rows = [("spec", "robustness", "verdict", "first violation")]
    for result in results:
        when = result.first_violation_time
        rows.append(
            (
                result.name,
                format_number(result.robustness),
                verdict_word(result.satisfied),
                "-" if when is None else f"t = {format_number(when)}",
            )
        )
    lines += format_table(rows, right_aligned={1})
    for result in results:
        if result.explanation is not None:
            lines += ["", *explanation_lines(result.name, result.explanation, spec_path)]
    return "\n".join(lines)


def explanation_lines(name: str, explanation: Explanation, spec_path: str) -> list[str]:
    """Say which predicate, at which sample, decides the robustness at the first sample.

    The witness is located as ``file:line:col`` in the spec file (clickable in editors); the
    chain lists the operators followed from the root by arg-min/arg-max.
    """
    witness = explanation.witness
    if witness is None:
        return [f"{name}: no predicate decides the value (a constant or an empty window)"]
    where = f"{spec_path}:{witness.line}:{witness.column}" if witness.line is not None else ""
    return [
        f"{name}: robustness {format_number(explanation.robustness)} is decided by "
        f"'{witness.predicate}' at t = {format_number(witness.time)} (sample {witness.index}), "
        f"where it is {format_number(witness.robustness)}",
        *([f"    predicate at {where}"] if where else []),
        f"    chain: {' -> '.join(step.operator for step in explanation.chain)}",
    ]


def verdict_word(satisfied: bool) -> str:
    """``satisfied``, or ``VIOLATED`` in capitals so that it stands out in a table."""
    return "satisfied" if satisfied else "VIOLATED"


def format_table(rows: Sequence[Sequence[str]], *, right_aligned: set[int]) -> list[str]:
    """Align the cells of ``rows`` (the first row is the heading) in columns two spaces apart.

    Columns listed in ``right_aligned`` (numbers) are right-aligned, the others left-aligned.
    """
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    return [
        "  ".join(
            cell.rjust(width) if k in right_aligned else cell.ljust(width)
            for k, (cell, width) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in rows
    ]
