"""``make demo``: check the shipped example traces against the shipped specs, print the verdicts.

Every car-following trace under ``examples/frarl/`` is checked against every spec of
``specs/frarl/ba.mtl`` and ``specs/frarl/acc.mtl``, and the generic ``examples/basic/``
trace against ``examples/basic/spec.mtl``. The table lists, per trace and spec, the
robustness at t = 0, the verdict, the first violation time, and whether the verdict is the one
the trace was built to show (:data:`EXPECTED`, written by hand from the scenarios that
``examples/make_examples.py`` simulates). The exit status is 0 when every verdict is the
expected one, else 1.

Run: ``python -m mtlfalsify.demo`` (or ``make demo``, which also sets up the virtualenv).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

from mtlfalsify.csv_io import read_trace
from mtlfalsify.report import SpecResult, evaluate, format_number, format_table, verdict_word
from mtlfalsify.resources import EXAMPLES_DIR, REPOSITORY_ROOT, SPECS_DIR
from mtlfalsify.spec import load_all

#: (folder of example traces, folder of the specs they are checked against).
SUITES = (
    (EXAMPLES_DIR / "frarl", SPECS_DIR / "frarl"),
    (EXAMPLES_DIR / "basic", EXAMPLES_DIR / "basic"),
)

#: The verdict each example trace was built to show, by trace file stem and spec name
#: (True = satisfied). ``safety`` and ``safe_distance`` mean the same in ba.mtl and acc.mtl.
EXPECTED: dict[str, dict[str, bool]] = {
    "following_safe": {"safety": True, "safe_distance": True, "keep_up": True},
    "tailgating": {"safety": True, "safe_distance": False, "keep_up": True},
    "collision": {"safety": False, "safe_distance": False, "keep_up": True},
    "reverse": {"safety": False, "safe_distance": True, "keep_up": False},
    "lagging": {"safety": True, "safe_distance": True, "keep_up": False},
    "trace": {"bounded": True, "responds": True},
}


def check_examples() -> Iterator[tuple[Path, Path, SpecResult]]:
    """Yield ``(trace file, spec file, result)`` for every example trace and shipped spec."""
    for trace_dir, spec_dir in SUITES:
        spec_files = sorted(spec_dir.glob("*.mtl"))
        for trace_path in sorted(trace_dir.glob("*.csv")):
            trace = read_trace(trace_path)
            for spec_path in spec_files:
                for spec in load_all(spec_path).values():
                    yield trace_path, spec_path, evaluate(spec, trace)


def main() -> int:
    """Print the verdict table; return 0 if every verdict is the expected one, else 1."""
    rows = [("trace", "spec file", "spec", "robustness", "verdict", "first violation", "as built")]
    unexpected = 0
    for trace_path, spec_path, result in check_examples():
        expected = EXPECTED.get(trace_path.stem, {}).get(result.name)
        matches = expected is None or expected == result.satisfied
        unexpected += not matches
        when = result.first_violation_time
        rows.append(
            (
                str(trace_path.relative_to(REPOSITORY_ROOT)),
                str(spec_path.relative_to(REPOSITORY_ROOT)),
                result.name,
                format_number(result.robustness),
                verdict_word(result.satisfied),
                "-" if when is None else f"t = {format_number(when)}",
                "?" if expected is None else ("yes" if matches else "NO"),
            )
        )
    print("Shipped example traces checked against the shipped specs (robustness at t = 0):\n")
    print("\n".join(format_table(rows, right_aligned={3})))
    if unexpected:
        print(f"\n{unexpected} verdict(s) differ from what the traces were built to show")
        return 1
    print(f"\nall {len(rows) - 1} verdicts are the ones the example traces were built to show")
    return 0


if __name__ == "__main__":
    sys.exit(main())
