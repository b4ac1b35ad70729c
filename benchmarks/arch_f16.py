"""ARCH-COMP F16 (ground collision avoidance, G[0, 15] altitude > 0) falsification, in pure Python.

The ARCH-COMP protocol on ``mtlfalsify.systems.F16``: per falsifier, independent runs (seeds
0, 1, ...) with a budget of simulations each, stopping at the first falsifying initial
attitude, over the benchmark's box (roll in [0.2, 0.2833] pi, pitch in [-0.4, -0.35] pi, yaw in
[-0.375, -0.125] pi). Reported per row: the falsification rate, the mean and median simulations
of the successful runs (a run's count is the position of its first falsifying candidate), the
best robustness (the lowest altitude found, ft) and the wall milliseconds per simulation.

The peer figure printed beside the table, Moonlight + TuRBO's 21.0 mean simulations (10/10
falsified), was measured on another model: the Simulink ``AeroBenchSim_2019a`` (Morelli's
polynomial aerodynamics, an always-on GCAS) from 2338 ft (``MoonLightSuite/
arch-comp-benchmarks``, ``models/F16``); ours is the MATLAB-script harness (Stevens & Lewis
tables, the GCAS that waits 2 s) from 4040 ft. ``--altitude 2338`` runs our model from
Moonlight's altitude, which is not their model either.

    .venv/bin/python benchmarks/arch_f16.py                       # 10 runs x 1500
    .venv/bin/python benchmarks/arch_f16.py --runs 3 --methods uniform --out f16.json

The table goes to stdout with the command that reruns it; the JSON goes where ``--out`` says
(default ``benchmarks/results/arch_f16.json``).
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
from mtlfalsify.systems.f16 import F16

RESULTS = Path(__file__).parent / "results"
PEER = "Moonlight + TuRBO: 21.0 mean simulations, 10/10 (AeroBenchSim_2019a from 2338 ft)"
HEADER = (
    f"{'altitude':>8} {'method':<14} {'rate':>5} {'mean':>7} {'median':>7} {'best rho':>10} "
    f"{'sim ms':>7} {'mon ms':>7}"
)


def run_row(altitude, method, runs, budget):
    """``runs`` seeded runs of ``method`` from ``altitude`` ft: one table row as a dict."""
    system = F16(altitude=altitude)
    space = system.default_search_space()
    spec = load_all(SPECS_DIR / "arch" / "f16.mtl")["F16"]
    results = [
        falsify(system, spec, space, method=method, budget=budget, seed=seed)
        for seed in range(runs)
    ]
    return {
        "altitude": altitude,
        "method": method,
        **summarise_runs(results),
    }


def print_row(row):
    """One line of the table."""
    print(f"{row['altitude']:>8.0f} {row['method']:<14} {stats_columns(row, 3)}", flush=True)


def main(argv=None):
    """Run the protocol, print the table and the rerun command, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--budget", type=int, default=1500)
    parser.add_argument("--altitude", type=float, nargs="+", default=[4040.0])
    parser.add_argument("--methods", nargs="+", default=["cross-entropy"])
    parser.add_argument("--out", metavar="JSON", help="where the JSON goes (default: results/)")
    args = parser.parse_args(argv)
    rerun = shlex.join(["python", "benchmarks/arch_f16.py", *(argv or sys.argv[1:])])
    print(f"ARCH-COMP F16, {args.runs} runs x budget {args.budget}; peer: {PEER}")
    print("ms: wall milliseconds per simulation in the simulator and the monitor")
    print(HEADER)
    start = time.perf_counter()
    rows = []
    for altitude in args.altitude:
        for method in args.methods:
            rows.append(run_row(altitude, method, args.runs, args.budget))
            print_row(rows[-1])
    total = time.perf_counter() - start
    print(f"total wall time {total:.1f} s")
    path = Path(args.out) if args.out else RESULTS / "arch_f16.json"
    payload = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "runs": args.runs,
        "budget": args.budget,
        "peer": PEER,
        "wall_time_s": total,
        "rows": rows,
    }
    write_results(path, payload, rerun)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
