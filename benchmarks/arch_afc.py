"""ARCH-COMP abstract fuel control (AFC27, AFC29, AFC33) falsification, in pure Python.

The ARCH-COMP protocol on ``mtlfalsify.systems.AbstractFuelControl``: per spec and falsifier,
independent runs (seeds 0, 1, ...) with a budget of simulations each, stopping at the first
falsifying input. AFC27 and AFC29 search the normal-mode inputs (instance 1: pedal piecewise
constant, 10 pieces in [0, 61.1], engine speed constant in [900, 1100] rpm), AFC33 the power
mode (instance 2: pedal in [61.2, 81.2]). Reported per row: the falsification rate, the mean
and median simulations of the successful runs (a run's count is the position of its first
falsifying candidate), the best robustness, and the wall milliseconds per simulation.

    .venv/bin/python benchmarks/arch_afc.py                       # 10 runs x 1500, all specs
    .venv/bin/python benchmarks/arch_afc.py --runs 3 --specs AFC33 --out afc33.json

The table goes to stdout with the command that reruns it; the JSON goes where ``--out`` says
(default ``benchmarks/results/falsification_afc.json``).
"""

from __future__ import annotations

import argparse
import platform
import shlex
import sys
import time
from pathlib import Path

from results_file import write_results
from run_summary import stats_columns, summarise_runs

from mtlfalsify.falsify import falsify
from mtlfalsify.resources import SPECS_DIR
from mtlfalsify.spec import load_all
from mtlfalsify.systems import load_system

SPECS = {"AFC27": 1, "AFC29": 1, "AFC33": 2}  # spec -> input instance
RESULTS = Path(__file__).parent / "results"
HEADER = (
    f"{'spec':<6} {'method':<14} {'rate':>5} {'mean':>7} {'median':>7} {'best rho':>10} "
    f"{'sim ms':>7} {'mon ms':>7}"
)


def run_row(spec_name, method, runs, budget):
    """``runs`` seeded runs of ``method`` on ``spec_name``: one table row as a dict."""
    system = load_system("afc")
    space = system.default_search_space(instance=SPECS[spec_name])
    spec = load_all(SPECS_DIR / "arch" / "afc.mtl")[spec_name]
    results = [
        falsify(system, spec, space, method=method, budget=budget, seed=seed)
        for seed in range(runs)
    ]
    return {
        "spec": spec_name,
        "instance": SPECS[spec_name],
        "method": method,
        **summarise_runs(results),
    }


def print_row(row):
    """One line of the table."""
    print(f"{row['spec']:<6} {row['method']:<14} {stats_columns(row, 5)}", flush=True)


def main(argv=None):
    """Run the protocol, print the table and the rerun command, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--budget", type=int, default=1500)
    parser.add_argument("--specs", nargs="+", choices=sorted(SPECS), default=sorted(SPECS))
    parser.add_argument("--methods", nargs="+", default=["cross-entropy"])
    parser.add_argument("--out", metavar="JSON", help="where the JSON goes (default: results/)")
    args = parser.parse_args(argv)
    rerun = shlex.join(["python", "benchmarks/arch_afc.py", *(argv or sys.argv[1:])])
    print(f"ARCH-COMP abstract fuel control, {args.runs} runs x budget {args.budget}")
    print("ms: wall milliseconds per simulation in the simulator and the monitor")
    print(HEADER)
    start = time.perf_counter()
    rows = []
    for spec_name in args.specs:
        for method in args.methods:
            rows.append(run_row(spec_name, method, args.runs, args.budget))
            print_row(rows[-1])
    total = time.perf_counter() - start
    print(f"total wall time {total:.1f} s")
    path = Path(args.out) if args.out else RESULTS / "falsification_afc.json"
    payload = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "runs": args.runs,
        "budget": args.budget,
        "wall_time_s": total,
        "rows": rows,
    }
    write_results(path, payload, rerun)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
