"""ARCH-COMP falsification benchmarks (chasing cars, automatic transmission), in pure Python.

The ARCH-COMP protocol: for every spec (CC1-CC5, CCx; AT1, AT2, AT51-AT54, AT6a/b/c/abc), input
instance (1: pchip through 7 knots; 2: piecewise constant with free switch times) and
falsifier, 10 independent runs (seeds 0..9) with a budget of 1500 simulations each, stopping at
the first falsifying input. Reported per row: the falsification rate, the mean and median
number of simulations of the successful runs (the ARCH convention; a run's count is the
position of its first falsifying candidate, the corner phase included), the ratio of our mean
to FalCAuN's ARCH 2026 mean, and the wall time per simulation split into the simulator, the
monitor and the falsifier's own bookkeeping. Published numbers of other tools are printed
alongside.

    .venv/bin/python benchmarks/falsification.py            # CC, both instances, ce and cma
    .venv/bin/python benchmarks/falsification.py --quick    # 3 runs, for development
    .venv/bin/python benchmarks/falsification.py --steps    # step-halving check of the model
    .venv/bin/python benchmarks/falsification.py --system at            # the AT rows
    .venv/bin/python benchmarks/falsification.py --system at --peers    # psy-taliro beside ours
    .venv/bin/python benchmarks/falsification.py --system at --hit-rates    # flat-spec samplers
    .venv/bin/python benchmarks/falsification.py --methods cma cma:boundary=clip,patience=20
    .venv/bin/python benchmarks/falsification.py --system at --seed-offset 10   # seeds 10..19
    .venv/bin/python benchmarks/falsification.py --compare a.json b.json   # rows across runs
    .venv/bin/python benchmarks/falsification.py --system at --instances 1 \
        --spec-files benchmarks/specs/*.mtl [--no-atom-switches]   # other specs; ties as before

A method is a registry name, optionally with options after a colon (``name:key=value,...``,
values read as JSON, else strings, as ``mtlfalsify falsify --option``:
:func:`mtlfalsify.falsify.registry.parse_method`); the same options apply to every row.
``--seed-offset S`` runs seeds ``S .. S + runs - 1`` instead of ``0 .. runs - 1`` (held-out
seeds for options chosen on the first ones).

Results are written as JSON to ``benchmarks/results/`` (overwriting the previous run), atomically
after every row, so a long run that is stopped keeps the rows it finished (``"complete": false``).
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from run_summary import summarise_runs

from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.falsify import falsify
from mtlfalsify.falsify.cross_entropy import bounds_or_uniform
from mtlfalsify.falsify.registry import parse_method
from mtlfalsify.resources import SPECS_DIR
from mtlfalsify.spec import load
from mtlfalsify.systems import AutomaticTransmission, ChasingCars

SPECS = ("CC1", "CC2", "CC3", "CC4", "CC5", "CCx")
AT_SPECS = ("AT1", "AT2", "AT51", "AT52", "AT53", "AT54", "AT6a", "AT6b", "AT6c", "AT6abc")
SYSTEMS = {"cc": (ChasingCars, SPECS), "at": (AutomaticTransmission, AT_SPECS)}
METHODS = ("cross-entropy", "cma")  # the default falsifier and the strongest adapter
RESULTS = Path(__file__).parent / "results"

# Published results as the tools report them in their own repositories (see issue 4):
# (falsified runs, runs, mean simulations); None where the source gives no number.
FALCAUN_ARCH2024 = {
    "CC1": (10, 10, 396),
    "CC2": (10, 10, 76),
    "CC3": (10, 10, 122),
    "CC4": (4, 10, 1256),
    "AT1": (10, 10, 896),
    "AT2": (10, 10, 256),
    "AT6a": (10, 10, 1002),
    "AT6b": (0, 10, None),
    "AT6c": (10, 10, 898),
    "AT6abc": (10, 10, 1232),
}
# MasWag/FalCAuN-ARCH-COMP FalCAuN_ARCH2026_summary.csv: "num falsified" of 10 runs and "mean
# total simulations" (its median equals its mean on every row: sdev 0).
FALCAUN_ARCH2026 = {
    "CC1": (10, 10, 198),
    "CC2": (10, 10, 38),
    "CC3": (10, 10, 61),
    "CC4": (10, 10, 474),
    "CCx": (0, 10, None),
    "AT1": (10, 10, 448),
    "AT2": (10, 10, 128),
    "AT6a": (10, 10, 501),
    "AT6b": (0, 10, None),
    "AT6c": (10, 10, 449),
    "AT6abc": (10, 10, 616),
}
ZLSCHECK_ARCH2020 = {
    "CC1": (None, 50, 8.8),
    "CC2": (None, 50, 4.7),
    "CC3": (None, 50, 23.4),
    "CC4": (32, 50, 125),
    "CC5": (None, 50, 2.0),
    "AT1": (None, 50, 2.3),
    "AT2": (None, 50, 9.2),
    "AT6a": (None, 50, 43),
    "AT6b": (8, 50, None),
    "AT6c": (3, 50, None),
}


class RobustnessOnly:
    """A spec that gives robustness only: the falsifiers rank ties as before atom switches."""

    def __init__(self, spec):
        self.spec, self.name, self.text = spec, spec.name, spec.text

    def robustness(self, trace):
        """The wrapped spec's robustness per trace."""
        return self.spec.robustness(trace)


def load_spec(entry):
    """``(label, spec)`` of an ARCH spec name (``specs/arch/<name>.mtl``) or a ``.mtl`` path."""
    if entry.endswith(".mtl"):
        return Path(entry).stem, load(entry)
    return entry, load(SPECS_DIR / "arch" / f"{entry}.mtl")


def run_protocol(
    specs,
    methods,
    runs,
    budget,
    system_name="cc",
    instances=(2,),
    write=None,
    seed_offset=0,
    atom_switches=True,
):
    """Every (spec, instance, method) row of ``runs`` runs (seeds ``seed_offset + i``).

    ``specs`` are ARCH names or ``.mtl`` paths (:func:`load_spec`); ``atom_switches=False``
    hands the falsifiers robustness only (:class:`RobustnessOnly`). ``write(rows)`` is called
    after each row.
    """
    system = SYSTEMS[system_name][0]()
    rows = []
    for entry in specs:
        spec_name, spec = load_spec(entry)
        if not atom_switches:
            spec = RobustnessOnly(spec)
        for instance in instances:
            space = system.default_search_space(instance=instance)
            for method in methods:
                name, options = parse_method(method)
                results = [
                    falsify(system, spec, space, name, budget, seed, options)
                    for seed in range(seed_offset, seed_offset + runs)
                ]
                rows.append({"instance": instance, **summarise(spec_name, method, results)})
                print_row(rows[-1])
                if write is not None:
                    write(rows)
    return rows


def summarise(spec_name, method, results):
    """One table row: the runs' ARCH summary with the spec, method and FalCAuN 2026 ratio."""
    row = summarise_runs(results)
    return {
        "spec": spec_name,
        "method": method,
        **row,
        "ratio_to_falcaun_2026": _ratio(spec_name, row["mean_simulations"]),
    }


def _ratio(spec, mean):
    """Our mean simulations over FalCAuN 2026's, None where either has no mean."""
    published = FALCAUN_ARCH2026.get(spec, (None, None, None))[2]
    return mean / published if mean is not None and published else None


def _published(table, spec):
    if spec not in table:
        return "-"
    hits, runs, mean = table[spec]
    rate = f"{hits}/{runs}" if hits is not None else f"?/{runs}"
    return rate if mean is None else f"{rate} {mean:g}"


HEADER = (
    f"{'spec':<6} {'inst':>4} {'method':<29} {'rate':>5} {'mean':>7} {'median':>7} "
    f"{'sim ms':>7} {'mon ms':>7} {'opt ms':>7}   {'FalCAuN 2026':>13} {'ratio':>6} "
    f"{'zlscheck 2020':>14}"
)


def print_row(row):
    def fmt(value):
        return "-" if value is None else f"{value:.1f}"

    ms = row["ms_per_simulation"]
    ratio = row["ratio_to_falcaun_2026"]
    print(
        f"{row['spec']:<6} {row.get('instance', 2):>4} {row['method']:<29} "
        f"{row['falsified']:>2}/{row['runs']:<2} "
        f"{fmt(row['mean_simulations']):>7} {fmt(row['median_simulations']):>7} "
        f"{ms['simulator']:>7.2f} {ms['monitor']:>7.2f} {ms['falsifier']:>7.2f}   "
        f"{_published(FALCAUN_ARCH2026, row['spec']):>13} "
        f"{'-' if ratio is None else f'{ratio:.3f}':>6} "
        f"{_published(ZLSCHECK_ARCH2020, row['spec']):>14}",
        flush=True,
    )


def compare(paths):
    """Each (spec, instance, method) row of the JSONs ``paths`` side by side, and pooled.

    A cell is the rate and the mean simulations of the successful runs; the pooled column
    counts every run of the row over all files.
    """
    tables = [json.loads(Path(path).read_text()) for path in paths]
    labels = [_seed_label(table) for table in tables]
    keys = dict.fromkeys((r["spec"], r["instance"], r["method"]) for t in tables for r in t["rows"])
    width = max(len(method) for _, _, method in keys)
    head = f"{'spec':<6} {'inst':>4} {'method':<{width}} " + " ".join(f"{x:>13}" for x in labels)
    print(f"{head} {'pooled':>13}   {'FalCAuN 2026':>13}")
    for spec, instance, method in keys:
        rows = [
            next(
                (
                    r
                    for r in t["rows"]
                    if (r["spec"], r["instance"], r["method"]) == (spec, instance, method)
                ),
                None,
            )
            for t in tables
        ]
        cells = [
            _cell(r["falsified"], r["runs"], r["mean_simulations"]) if r else "-" for r in rows
        ]
        found = [r for r in rows if r]
        hits = [
            n
            for r in found
            for n, rho in zip(r["simulations_per_run"], r["robustness_per_run"], strict=True)
            if rho < 0
        ]
        pooled = _cell(len(hits), sum(r["runs"] for r in found), np.mean(hits) if hits else None)
        print(
            f"{spec:<6} {instance:>4} {method:<{width}} "
            + " ".join(f"{c:>13}" for c in cells)
            + f" {pooled:>13}   {_published(FALCAUN_ARCH2026, spec):>13}"
        )


def _seed_label(table):
    seeds = table.get("seeds") or list(range(table["runs"]))
    return f"seeds {seeds[0]}..{seeds[-1]}"


def _cell(falsified, runs, mean):
    return f"{falsified}/{runs}" + ("" if mean is None else f" {mean:.0f}")


def step_halving(samples, seed=0, system_name="cc"):
    """Robustness of every spec on random instance-2 inputs, default max_step vs its half."""
    model, specs = SYSTEMS[system_name]
    space = model().default_search_space(instance=2)
    points = np.random.default_rng(seed).random((samples, space.dim))
    x0, inputs = space.decode(points)
    step = model().max_step
    coarse = model(max_step=step).simulate(x0, inputs, space.times)
    fine = model(max_step=step / 2).simulate(x0, inputs, space.times)
    rows = []
    print(f"max_step {step} vs {step / 2}")
    print(f"{'spec':<6} {'median |drho|':>14} {'90% |drho|':>11} {'max |drho|':>11} {'flips':>8}")
    for spec_name in specs:
        spec = load(SPECS_DIR / "arch" / f"{spec_name}.mtl")
        a, b = spec.robustness(coarse), spec.robustness(fine)
        diff = np.abs(a - b)
        row = {
            "spec": spec_name,
            "median": float(np.median(diff)),
            "q90": float(np.quantile(diff, 0.9)),
            "max": float(diff.max()),
            "sign_flips": int(np.sum((a < 0) != (b < 0))),
            "samples": samples,
        }
        rows.append(row)
        print(
            f"{spec_name:<6} {row['median']:>14.2e} {row['q90']:>11.2e} {row['max']:>11.2e} "
            f"{row['sign_flips']:>4}/{samples}"
        )
    return rows


#: Per-coordinate samplers of the unit box, name -> sample(rng, n, d).
SAMPLERS = {
    "uniform": lambda rng, n, d: rng.random((n, d)),
    "Beta(0.2, 0.2)": lambda rng, n, d: rng.beta(0.2, 0.2, (n, d)),
    "random vertex": lambda rng, n, d: rng.integers(0, 2, (n, d)).astype(float),
    # cross-entropy's flat rounds draw q = 0.5
    **{
        f"bound w.p. {q:g}, else uniform": partial(bounds_or_uniform, q=q)
        for q in (0.4, 0.5, 0.6, 0.75)
    },
}


def hit_rates(system_name, specs, samples=30_000, instance=1, seed=1, chunk=2000, samplers=None):
    """Share of each sampler's points that violate each spec (no search: rho < 0 per sample).

    On a spec whose robustness is flat until violated (AT51-AT54), a falsifier is a sampler
    and this share is its chance per simulation. Also the share among the fifth of the points
    whose atoms change truth most often (``Spec.atom_switches``, at or above its 80%
    quantile), against the rest: what cross-entropy's tie-break by switch counts can gain.
    Every sampler draws from its own ``default_rng(seed)`` in chunks of ``chunk`` points.
    """
    system = SYSTEMS[system_name][0]()
    space = system.default_search_space(instance=instance)
    loaded = {name: load_spec(name)[1] for name in specs}
    print(f"hit rates of {samples} samples, instance {instance}, seed {seed}")
    header = " ".join(f"{name + ' all / top fifth / rest':>31}" for name in specs)
    print(f"{'sampler':<32} {header}")
    rows = []
    for sampler in samplers or SAMPLERS:
        sample = SAMPLERS[sampler]
        rng = np.random.default_rng(seed)
        violated = {name: [] for name in specs}
        switches = {name: [] for name in specs}
        for start in range(0, samples, chunk):
            x0, inputs = space.decode(sample(rng, min(chunk, samples - start), space.dim))
            traces = system.simulate(x0, inputs, space.times)
            for name, spec in loaded.items():
                violated[name].append(np.asarray(spec.robustness(traces)) < 0)
                switches[name].append(np.asarray(spec.atom_switches(traces)))
        row = {"sampler": sampler, "samples": samples, "violations": {}, "top_fifth": {}}
        cells = []
        for name in specs:
            hit, count = np.concatenate(violated[name]), np.concatenate(switches[name])
            threshold = float(np.quantile(count, 0.8))
            top = count >= threshold
            row["violations"][name] = int(hit.sum())
            row["top_fifth"][name] = {
                "threshold": threshold,
                "samples": int(top.sum()),
                "violations": int(hit[top].sum()),
                "rest_violations": int(hit[~top].sum()),
            }
            parts = ((hit, 8), (hit[top], 9), (hit[~top], 9))
            cells.append(" ".join(_share(h, width) for h, width in parts))
        rows.append(row)
        print(f"{sampler:<32} " + " ".join(f"{c:>31}" for c in cells), flush=True)
    return rows


def _share(hits, width):
    """``hits``' share of True as a percentage ``width`` wide, ``-`` for no samples."""
    return f"{100 * hits.mean():>{width}.3f}%" if hits.size else f"{'-':>{width + 1}}"


def throughput(system_name, batch=2000, seed=0):
    """Simulated runs per second of one batch of random instance-2 inputs (compiled first)."""
    system = SYSTEMS[system_name][0]()
    space = system.default_search_space(instance=2)
    x0, inputs = space.decode(np.random.default_rng(seed).random((batch, space.dim)))
    system.simulate(x0, {k: v[:2] for k, v in inputs.items()}, space.times)  # compile
    start = time.perf_counter()
    system.simulate(x0, inputs, space.times)
    rate = batch / (time.perf_counter() - start)
    print(
        f"{system_name}: {rate:.0f} simulated {space.horizon:g}-s runs per second (batch {batch})"
    )
    return {"system": system_name, "batch": batch, "runs_per_second": rate}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 runs per row")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--budget", type=int, default=1500)
    parser.add_argument(
        "--seed-offset", type=int, default=0, metavar="S", help="seeds S .. S + runs - 1"
    )
    parser.add_argument("--system", choices=sorted(SYSTEMS), default="cc")
    parser.add_argument("--specs", nargs="+", choices=SPECS + AT_SPECS, help="default: all")
    parser.add_argument(
        "--spec-files", nargs="+", metavar="MTL", help="these .mtl files instead of --specs"
    )
    parser.add_argument(
        "--no-atom-switches",
        action="store_true",
        help="falsifiers told robustness only (ties ranked as before Spec.atom_switches)",
    )
    parser.add_argument(
        "--peers", action="store_true", help="psy-taliro's optimisers beside ours (peers.py)"
    )
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument(
        "--instances", nargs="+", type=int, choices=(1, 2), default=[1, 2], help="input instances"
    )
    parser.add_argument("--steps", action="store_true", help="only the step-halving check")
    parser.add_argument("--throughput", action="store_true", help="only simulated runs/s")
    parser.add_argument(
        "--hit-rates", action="store_true", help="only the samplers' violation rates (--specs)"
    )
    parser.add_argument("--samples", type=int, default=30_000, help="per sampler (--hit-rates)")
    parser.add_argument(
        "--samplers", nargs="+", choices=list(SAMPLERS), help="--hit-rates: these (default: all)"
    )
    parser.add_argument("--out", metavar="JSON", help="where the JSON goes (default: results/)")
    parser.add_argument(
        "--compare",
        nargs="+",
        metavar="JSON",
        help="only print the rows of these runs side by side",
    )
    args = parser.parse_args(argv)
    if args.spec_files and args.peers:
        parser.error("--peers runs the ARCH specs by name; give --specs, not --spec-files")
    if args.seed_offset < 0:
        parser.error(f"--seed-offset must be a non-negative integer, got {args.seed_offset}")
    rerun = shlex.join(["python", "benchmarks/falsification.py", *(argv or sys.argv[1:])])
    RESULTS.mkdir(exist_ok=True)
    meta = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
    }
    if args.compare:
        compare(args.compare)
        print(f"rerun: {rerun}")
        return 0
    if args.throughput:
        print(json.dumps(throughput(args.system)))
        print(f"rerun: {rerun}")
        return 0
    if args.hit_rates:
        default = ("AT51", "AT52", "AT53", "AT54") if args.system == "at" else SPECS
        rows = hit_rates(
            args.system, args.specs or list(default), samples=args.samples, samplers=args.samplers
        )
        stem = "falsification" if args.system == "cc" else f"falsification_{args.system}"
        path = Path(args.out or RESULTS / f"{stem}_hit_rates.json")
        text = json.dumps({**meta, "command": rerun, "instance": 1, "rows": rows}, indent=2)
        atomic_write_text(path, text + "\n", overwrite=True)
        print(f"wrote {path}", file=sys.stderr)
        print(f"rerun: {rerun}")
        return 0
    if args.steps:
        rows = step_halving(samples=200, system_name=args.system)
        name = {"cc": "chasing_cars", "at": "automatic_transmission"}[args.system]
        path = RESULTS / f"{name}_steps.json"
        atomic_write_text(path, json.dumps({**meta, "rows": rows}, indent=2) + "\n", overwrite=True)
        print(f"wrote {path}", file=sys.stderr)
        print(f"rerun: {rerun}")
        return 0
    runs = 3 if args.quick else args.runs
    specs = args.spec_files or args.specs or list(SYSTEMS[args.system][1])
    if args.peers:
        from peers import compare_with_staliro

        rows = compare_with_staliro(args.system, specs, runs, args.budget)
        path = Path(args.out or RESULTS / f"falsification_peers_{args.system}.json")
        text = json.dumps({**meta, "runs": runs, "rows": rows}, indent=2) + "\n"
        atomic_write_text(path, text, overwrite=True)
        print(f"wrote {path}", file=sys.stderr)
        print(f"rerun: {rerun}")
        return 0
    title = {"cc": "chasing cars", "at": "automatic transmission"}[args.system]
    instances = " and ".join(map(str, args.instances))
    seeds = f"seeds {args.seed_offset}..{args.seed_offset + runs - 1}"
    print(f"ARCH-COMP {title}, instance {instances}, {runs} runs ({seeds}) x budget {args.budget}")
    print(f"rerun: {rerun}")
    print("ms: wall milliseconds per simulation in the simulator, monitor, and falsifier")
    print("ratio: our mean simulations / FalCAuN ARCH 2026's")
    print(HEADER)
    stem = "falsification" if args.system == "cc" else f"falsification_{args.system}"
    path = Path(args.out or RESULTS / (f"{stem}_quick.json" if args.quick else f"{stem}.json"))
    start = time.perf_counter()

    def write(rows, complete=False):
        payload = {
            **meta,
            "command": rerun,
            "complete": complete,
            "runs": runs,
            "seeds": list(range(args.seed_offset, args.seed_offset + runs)),
            "budget": args.budget,
            "instances": args.instances,
            "atom_switches": not args.no_atom_switches,
            "wall_time_s": time.perf_counter() - start,
            "rows": rows,
            "published": {
                "FalCAuN ARCH 2026": FALCAUN_ARCH2026,
                "FalCAuN ARCH 2024": FALCAUN_ARCH2024,
                "zlscheck ARCH 2020": ZLSCHECK_ARCH2020,
            },
        }
        atomic_write_text(path, json.dumps(payload, indent=2) + "\n", overwrite=True)

    rows = run_protocol(
        specs, args.methods, runs, args.budget, args.system, args.instances, write,
        args.seed_offset, atom_switches=not args.no_atom_switches,
    )  # fmt: skip
    write(rows, complete=True)
    print(f"total wall time {time.perf_counter() - start:.1f} s")
    print(f"wrote {path}", file=sys.stderr)
    print(f"rerun: {rerun}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
