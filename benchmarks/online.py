"""Online monitoring benchmark: ours against mstlo-python and rtamt, in the same run.

The three formulas of issue 13 on one stream of 20,000 samples at 1 Hz:

    G   G[0,1000] (x > 0)
    IMP G[0,1000] (x > 0.5 -> F[0,100] (x < 0))
    U   (x < 0.5) U[0,1000] (x < 0)

Ours (``Spec.online``): per-sample ``update`` (verdicts at the sample that finalises them),
with Python floats and with numpy scalars (``np.float64`` objects made before the loop, as
the floats are; and the loop over the arrays themselves, which makes them inside the timed
loop: what iterating over a float64 array costs the caller is in that figure; ``update``
takes the C path of mtlfalsify/online/native_update.py where it builds, and the "Python
update" column forces ``MTLFALSIFY_NATIVE=off``, the path without a C compiler), per-sample
``update`` with ``block=1000`` (evaluated 1,000 samples at a time: verdicts up to 999
samples late), ``update_many`` in chunks of 1,000, and 1,024 streams in lockstep, one
sample each per call (``block=1`` and ``block=64``). Peers: mstlo-python (``update`` per
sample, ``update_batch`` in chunks of 1,000; delayed quantitative semantics) and rtamt's
discrete-time online monitor (``update`` after ``pastify``; a shorter stream where it is
slow). Rates are samples (or stream-samples) per second, the median of ``--repeats`` runs
(the per-sample runs of ours and mstlo's ``update`` interleaved, round by round, so that a
change of load on the shared machine falls on both alike);
ours are checked to equal the offline ``robustness_signal`` exactly, off the clock. The timed
per-sample loops drop each call's verdicts, as the peers' loops drop their outputs (a run
that keeps them all is checked first); ``update_keeping`` times the loop that keeps every
verdict (20,000 objects the garbage collector walks, which costs a full collection now and
then: numba's import leaves ~10^5 tracked objects). Then a
memory-flatness check: a 10^7-sample stream in chunks of 10^4 per formula, resident memory
(RSS) sampled along the way. Then formulas with arithmetic atoms (``x*x - 2*y > 0.5`` in the
three formulas' shapes, and the car-following safe distance with its lets and consts under
``G[0,1000]`` and, as specs/frarl/ba.mtl ships it, under an unbounded ``G`` whose verdicts
are final at ``finish()``): ours per sample (floats and numpy scalars), in chunks and in
lockstep, and rtamt on the first. The tables give the ratios: per-sample update to mstlo's
(floats and numpy scalars), chunks of 1,000 to mstlo's ``update_batch``, ours to rtamt.

Usage::

    .venv/bin/python benchmarks/online.py [--out PATH] [--repeats N] [--memory-samples N]
        [--formulas G,IMP,U] [--arithmetic ARITH,ARITH_IMP,ARITH_U,SAFE,SAFE_G]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mtlfalsify import Trace, parse  # noqa: E402
from mtlfalsify.atomic import atomic_write_text  # noqa: E402
from mtlfalsify.online import native_update  # noqa: E402

DEFAULT_OUT = ROOT / "benchmarks" / "results" / "online.json"
FORMULAS = {
    "G": "G[0,1000] (x > 0)",
    "IMP": "G[0,1000] (x > 0.5 -> F[0,100] (x < 0))",
    "U": "(x < 0.5) U[0,1000] (x < 0)",
}
MSTLO_TEXT = {
    "G": "G[0, 1000](x > 0)",
    "IMP": "G[0, 1000]((x > 0.5) -> F[0, 100](x < 0))",
    "U": "(x < 0.5) U[0, 1000] (x < 0)",
}
RTAMT_TEXT = {
    "G": "always[0,1000](x > 0)",
    "IMP": "always[0,1000]((x > 0.5) implies (eventually[0,100](x < 0)))",
    "U": "(x < 0.5) until[0,1000] (x < 0)",
}
#: rtamt's samples per formula (its bounded until is O(w^2) per sample).
RTAMT_SAMPLES = {"G": 3000, "IMP": 1500, "U": 60}
SAMPLES = 20_000
CHUNK = 1_000
STREAMS = 1_024
LOCKSTEP_SAMPLES = 1_500


#: Which clock the rates use: "cpu" (process time, robust to other load) or "wall".
CLOCK = {"name": "cpu"}


def timed_together(runs: dict, repeats: int) -> dict[str, tuple[float, float]]:
    """Median (CPU, wall-clock) seconds of each of ``runs`` over ``repeats`` rounds.

    ``runs`` maps a name to ``(run, verify)``; each round runs every one once, in turn, so
    a change of the machine's load (it is shared) falls on all of them alike: ratios of runs
    timed together are what to compare. ``verify(result)`` (or None) checks what a run
    returned, off the clock (the peers' runs only feed samples too: reading every verdict's
    arrays is the caller's cost, not the monitor's).
    """
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    wall: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, (run, verify) in runs.items():
            started, started_cpu = time.perf_counter(), time.process_time()
            result = run()
            wall[name].append(time.perf_counter() - started)
            cpu[name].append(time.process_time() - started_cpu)
            if verify is not None:
                verify(result)
    return {name: (statistics.median(cpu[name]), statistics.median(wall[name])) for name in runs}


def timed(run, repeats: int, verify=None) -> float:
    """Median seconds of ``run()`` over ``repeats`` runs, by :data:`CLOCK`.

    The wall-clock medians are kept too (``WALL``): on a machine shared with other work the
    process time is the stabler figure; both peers run in this process, so both are fair.
    """
    cpu, wall = timed_together({"run": (run, verify)}, repeats)["run"]
    WALL.append(wall)
    return cpu if CLOCK["name"] == "cpu" else wall


#: Wall-clock medians of every timing, in order (for the JSON file).
WALL: list[float] = []


def ours(name: str, x: np.ndarray, repeats: int, peer_update=None) -> dict:
    """Our rates on formula ``name``; ``peer_update``: mstlo's per-sample run (or None).

    The per-sample runs (floats, numpy scalars, over the arrays) and the peer's are timed
    together (:func:`timed_together`); the peer's rates come back under ``"peer_update"``.
    """
    spec = parse(FORMULAS[name])
    times = np.arange(x.size, dtype=np.float64)
    expected = spec.robustness_signal(Trace(times, {"x": x}))
    rates = {}

    def per_sample(block: int, numpy_scalars: bool = False, keep: bool = False, arrays=False):
        """A run of ``update`` over the stream.

        ``numpy_scalars``: the times and values are ``np.float64`` objects made before the
        loop (as the floats are: the two loops differ only in what ``update`` is given);
        ``arrays``: the loop iterates over the arrays themselves, which makes each sample's
        two scalars inside the timed loop (the caller's cost, about 20 ns a sample here).
        ``keep``: the caller keeps every verdict (returned: each is an object the garbage
        collector then walks); else each call's verdicts are dropped, as mstlo's loop below
        drops its outputs.
        """

        def run():
            monitor = spec.online(block=block)
            if arrays:
                pairs = zip(times, x, strict=True)
            elif numpy_scalars:
                pairs = zip(tn, xn, strict=True)
            else:
                pairs = zip(ts, xs, strict=True)
            if not keep:
                for t, v in pairs:
                    monitor.update(t, x=v)
                monitor.finish()
                return None
            out = [monitor.update(t, x=v) for t, v in pairs]
            out.append(monitor.finish())
            return out

        return run

    def verified(block: int, numpy_scalars: bool = False):
        """:func:`per_sample`'s dropping run, once a keeping run checked equal to offline."""
        check(per_sample(block, numpy_scalars, keep=True)(), expected, name)
        return per_sample(block, numpy_scalars)

    def python_update(run):
        """``run`` with the Python update (``MTLFALSIFY_NATIVE=off``): the C path's baseline."""

        def forced():
            with native_side("off"):
                return run()

        return forced

    def verify(out: list) -> None:
        check(out, expected, name)

    ts, xs = times.tolist(), x.tolist()
    tn, xn = list(times), list(x)  # (np.float64 objects)

    def chunked():
        monitor = spec.online()
        out = [
            monitor.update_many(times[i : i + CHUNK], {"x": x[i : i + CHUNK]})
            for i in range(0, x.size, CHUNK)
        ]
        out.append(monitor.finish())
        return out

    wall = {}
    check(python_update(per_sample(1, keep=True))(), expected, name)
    together = {
        "update": (verified(1), None),
        "update_numpy": (verified(1, numpy_scalars=True), None),
        "update_numpy_arrays": (per_sample(1, arrays=True), None),
        "update_python": (python_update(per_sample(1)), None),
    }
    if peer_update is not None:
        together["peer_update"] = (peer_update, None)
    by_clock = {}
    for key, (cpu, elapsed) in timed_together(together, repeats).items():
        by_clock[key] = x.size / (cpu if CLOCK["name"] == "cpu" else elapsed)
        wall[key] = x.size / elapsed
    peer = {"rates": by_clock.pop("peer_update", None), "wall": wall.pop("peer_update", None)}
    rates.update(by_clock)
    rates["update_keeping"] = x.size / timed(per_sample(1, keep=True), repeats, verify)
    wall["update_keeping"] = x.size / WALL[-1]
    rates["update_block1000"] = x.size / timed(verified(1000), repeats)
    wall["update_block1000"] = x.size / WALL[-1]
    rates["update_many_1000"] = x.size / timed(chunked, repeats, verify)
    wall["update_many_1000"] = x.size / WALL[-1]
    rng = np.random.default_rng(7)
    batch = rng.uniform(-1.0, 1.0, (STREAMS, LOCKSTEP_SAMPLES)) + 0.2
    batch_expected = spec.robustness_signal(Trace(times[:LOCKSTEP_SAMPLES], {"x": batch}))

    def lockstep(block: int):
        def run():
            monitor = spec.online(batch=STREAMS, block=block)
            columns = np.ascontiguousarray(batch.T)
            out = [monitor.update(float(t), x=columns[t]) for t in range(LOCKSTEP_SAMPLES)]
            out.append(monitor.finish())
            rho = np.concatenate([o.robustness for o in out], axis=1)
            if not np.array_equal(rho, batch_expected):
                raise AssertionError(f"{name}: lockstep verdicts differ from the offline signal")

        return run

    total = STREAMS * LOCKSTEP_SAMPLES
    rates["lockstep_1024"] = total / timed(lockstep(1), max(1, repeats // 2))
    wall["lockstep_1024"] = total / WALL[-1]
    rates["lockstep_1024_block64"] = total / timed(lockstep(64), max(1, repeats // 2))
    wall["lockstep_1024_block64"] = total / WALL[-1]
    return {"delay": spec.online().delay, "rates": rates, "wall_rates": wall, "peer": peer}


@contextlib.contextmanager
def native_side(side: str):
    """Force ``MTLFALSIFY_NATIVE`` to ``side`` inside the block (monitors bound there keep it)."""
    before = os.environ.get(native_update.NATIVE_VARIABLE)
    os.environ[native_update.NATIVE_VARIABLE] = side
    native_update.native_module.cache_clear()
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(native_update.NATIVE_VARIABLE, None)
        else:
            os.environ[native_update.NATIVE_VARIABLE] = before
        native_update.native_module.cache_clear()


def check(outputs: list, expected: np.ndarray, name: str) -> None:
    rho = np.concatenate([o.robustness for o in outputs])
    if not np.array_equal(rho, expected):
        raise AssertionError(f"{name}: online verdicts differ from the offline signal")


#: Formulas whose atoms are arithmetic (lets and consts included): ours and rtamt (mstlo's
#: predicates compare a signal with a number; it has no arithmetic).
ARITHMETIC = {
    "ARITH": "G[0,1000] (x*x - 2*y > 0.5)",
    "ARITH_IMP": "G[0,1000] (x*x - 2*y > 0.5 -> F[0,100] (abs(x) / 2 < y))",
    "ARITH_U": "(x*x - 2*y < 0.5) U[0,1000] (x + y < -1.5)",
    "SAFE": (
        "const a_max = 10\nconst delta = 0.3\n"
        "let s_safe = (v_ego^2 - v_lead^2) / (2 * a_max) + v_ego * delta\n"
        "spec safe_distance = G[0,1000] (gap >= s_safe)"
    ),
    "SAFE_G": (  # (specs/frarl/ba.mtl's safe_distance)
        "const a_max = 10\nconst delta = 0.3\n"
        "let s_safe = (v_ego^2 - v_lead^2) / (2 * a_max) + v_ego * delta\n"
        "spec safe_distance = G (gap >= s_safe)"
    ),
}
RTAMT_ARITHMETIC = {"ARITH": "always[0,1000]((x*x - 2*y) > 0.5)"}


def arithmetic(name: str, repeats: int) -> dict:
    """Our per-sample, chunked and lockstep rates on an arithmetic formula; rtamt's update."""
    spec = parse(ARITHMETIC[name])
    rng = np.random.default_rng(5)
    names = sorted(spec.signals)
    low, high = (0.0, 30.0) if name.startswith("SAFE") else (-1.5, 1.5)
    columns = {k: rng.uniform(low, high, SAMPLES) for k in names}
    times = np.arange(SAMPLES, dtype=np.float64)
    expected = spec.robustness_signal(Trace(times, columns))
    samples = [{k: float(columns[k][i]) for k in names} for i in range(SAMPLES)]
    numpy_samples = [{k: columns[k][i] for k in names} for i in range(SAMPLES)]  # np.float64

    def per_sample(numpy_scalars: bool = False, keep: bool = False):
        """A run of ``update`` (``keep``: every verdict kept and returned, else dropped)."""
        monitor = spec.online()
        stream = (list(times), numpy_samples) if numpy_scalars else (times.tolist(), samples)
        pairs = zip(*stream, strict=True)
        if not keep:
            for t, sample in pairs:
                monitor.update(t, **sample)
            monitor.finish()
            return None
        out = [monitor.update(t, **sample) for t, sample in pairs]
        out.append(monitor.finish())
        return out

    def chunked():
        monitor = spec.online()
        out = [
            monitor.update_many(
                times[i : i + CHUNK], {k: v[i : i + CHUNK] for k, v in columns.items()}
            )
            for i in range(0, SAMPLES, CHUNK)
        ]
        out.append(monitor.finish())
        return out

    batch = {k: rng.uniform(low, high, (LOCKSTEP_SAMPLES, STREAMS)) for k in names}  # (t, B)
    batch_expected = spec.robustness_signal(
        Trace(times[:LOCKSTEP_SAMPLES], {k: np.ascontiguousarray(v.T) for k, v in batch.items()})
    )

    def lockstep():
        monitor = spec.online(batch=STREAMS)
        out = [
            monitor.update(float(t), **{k: v[t] for k, v in batch.items()})
            for t in range(LOCKSTEP_SAMPLES)
        ]
        out.append(monitor.finish())
        rho = np.concatenate([o.robustness for o in out], axis=1)
        if not np.array_equal(rho, batch_expected):
            raise AssertionError(f"{name}: lockstep verdicts differ from the offline signal")

    def verify(out: list | None) -> None:
        if out is not None:
            check(out, expected, name)

    check(per_sample(keep=True), expected, name)  # (the timed runs below drop the verdicts)
    check(per_sample(numpy_scalars=True, keep=True), expected, name)
    rates, wall = {}, {}
    for key, run, count in (
        ("update", per_sample, SAMPLES),
        ("update_numpy", lambda: per_sample(numpy_scalars=True), SAMPLES),
        ("update_many_1000", chunked, SAMPLES),
        ("lockstep_1024", lockstep, STREAMS * LOCKSTEP_SAMPLES),
    ):
        rates[key] = count / timed(run, repeats, verify)
        wall[key] = count / WALL[-1]
    row = {
        "formula": name,
        "text": ARITHMETIC[name],
        "ours": {"delay": spec.online().delay, "rates": rates, "wall_rates": wall},
    }
    if name in RTAMT_ARITHMETIC:
        row["rtamt"] = rtamt_arithmetic(RTAMT_ARITHMETIC[name], columns, repeats)
    return row


def rtamt_arithmetic(text: str, columns: dict, repeats: int) -> dict:
    """The rtamt discrete-time online ``update`` on an arithmetic formula (3,000 samples)."""
    import rtamt

    samples = 3000
    rows = [[(k, float(v[i])) for k, v in columns.items()] for i in range(samples)]

    def run():
        spec = rtamt.StlDiscreteTimeSpecification()
        for k in columns:
            spec.declare_var(k, "float")
        spec.spec = text
        spec.parse()
        spec.pastify()
        for t, row in enumerate(rows):
            spec.update(t, row)

    rate = samples / timed(run, max(1, repeats // 2))
    return {
        "samples": samples,
        "rates": {"update": rate},
        "wall_rates": {"update": samples / WALL[-1]},
    }


def arithmetic_table(rows: list[dict], key: str = "rates") -> str:
    """Markdown table of the arithmetic formulas (``key``: which clock)."""
    lines = [
        "| formula | delay | ours update (floats / numpy scalars) | ours chunks of 1000 "
        "| ours 1024 lockstep | rtamt update | update / rtamt (floats / numpy) |",
        "|---" * 7 + "|",
    ]
    for row in rows:
        rates = row["ours"][key]
        peer = row.get("rtamt", {}).get(key, {}).get("update")
        ratio = (
            f"{rates['update'] / peer:.1f}x / {rates['update_numpy'] / peer:.1f}x" if peer else "-"
        )
        text = row["text"].splitlines()[-1]
        lines.append(
            f"| `{text}` | {row['ours']['delay']:g} | {_rate(rates['update'])} / "
            f"{_rate(rates['update_numpy'])} | {_rate(rates['update_many_1000'])} | "
            f"{_rate(rates['lockstep_1024'])} | {_rate(peer)} | {ratio} |"
        )
    return "\n".join(lines)


def mstlo_per_sample(name: str, x: np.ndarray):
    """The per-sample run of mstlo on formula ``name`` (timed beside ours), or None."""
    try:
        import mstlo_python
    except ImportError:
        return None
    formula = mstlo_python.parse_formula(MSTLO_TEXT[name])
    values = x.tolist()

    def per_sample():
        monitor = mstlo_python.Monitor(formula, semantics="DelayedQuantitative")
        for t, v in enumerate(values):
            monitor.update("x", v, float(t))

    return per_sample


def mstlo(name: str, x: np.ndarray, repeats: int, update: dict) -> dict:
    """The rates of mstlo: ``update`` (timed with ours: :func:`ours`'s ``"peer"``), batches."""
    try:
        import mstlo_python
    except ImportError:
        return {"error": "mstlo-python is not installed (pip install mstlo-python)"}
    formula = mstlo_python.parse_formula(MSTLO_TEXT[name])
    steps = [("x", v, float(t)) for t, v in enumerate(x.tolist())]

    def batched():
        monitor = mstlo_python.Monitor(formula, semantics="DelayedQuantitative")
        for i in range(0, len(steps), CHUNK):
            monitor.update_batch(steps[i : i + CHUNK])

    rates = {"update": update["rates"]}
    wall = {"update": update["wall"]}
    rates["update_batch_1000"] = x.size / timed(batched, repeats)
    wall["update_batch_1000"] = x.size / WALL[-1]
    return {"version": mstlo_python.__version__, "rates": rates, "wall_rates": wall}


def rtamt_rate(name: str, x: np.ndarray, repeats: int) -> dict:
    import importlib.metadata

    import rtamt

    samples = RTAMT_SAMPLES[name]
    values = x[:samples].tolist()

    def run():
        spec = rtamt.StlDiscreteTimeSpecification()
        spec.declare_var("x", "float")
        spec.spec = RTAMT_TEXT[name]
        spec.parse()
        spec.pastify()
        for t, v in enumerate(values):
            spec.update(t, [("x", v)])

    rate = samples / timed(run, max(1, repeats // 2))
    return {
        "version": importlib.metadata.version("rtamt"),
        "samples": samples,
        "rates": {"update": rate},
        "wall_rates": {"update": samples / WALL[-1]},
    }


def rss_bytes() -> int:
    """Resident memory of this process (Linux /proc; 0 elsewhere)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except OSError:
        return 0
    return pages * os.sysconf("SC_PAGE_SIZE")


def memory(name: str, samples: int) -> dict:
    spec = parse(FORMULAS[name])
    monitor = spec.online()
    rng = np.random.default_rng(11)
    chunk = 10_000
    readings = []
    started = time.perf_counter()
    for first in range(0, samples, chunk):
        times = np.arange(first, first + chunk, dtype=np.float64)
        monitor.update_many(times, {"x": rng.uniform(-1.0, 1.0, chunk) + 0.2})
        if (first // chunk) % max(1, samples // chunk // 20) == 0:
            readings.append(rss_bytes())
    seconds = time.perf_counter() - started
    settled = readings[len(readings) // 10 :]  # after warm-up
    return {
        "samples": samples,
        "seconds": seconds,
        "rss_mib_first": readings[0] / 2**20,
        "rss_mib_last": readings[-1] / 2**20,
        "rss_mib_growth_after_warmup": (max(settled) - settled[0]) / 2**20,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON results file")
    parser.add_argument("--repeats", type=int, default=3, help="runs per timing (median)")
    parser.add_argument(
        "--memory-samples", type=int, default=10**7, help="stream length of the memory check"
    )
    parser.add_argument("--formulas", default=",".join(FORMULAS), help="comma-separated")
    parser.add_argument(
        "--arithmetic", default=",".join(ARITHMETIC), help="arithmetic formulas ('' for none)"
    )
    parser.add_argument(
        "--clock", choices=("cpu", "wall"), default="cpu", help="time rates by (default: cpu)"
    )
    args = parser.parse_args(argv)
    CLOCK["name"] = args.clock
    command = shlex.join(
        [".venv/bin/python", "benchmarks/online.py", *(sys.argv[1:] if argv is None else argv)]
    )
    load_start = os.getloadavg()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {load_start}"
    )
    x = np.random.default_rng(2026).uniform(-1.0, 1.0, SAMPLES) + 0.2
    rows = []
    for name in args.formulas.split(","):
        mine = ours(name, x, args.repeats, mstlo_per_sample(name, x))
        row = {
            "formula": name,
            "text": FORMULAS[name],
            "ours": mine,
            "mstlo": mstlo(name, x, args.repeats, mine.pop("peer")),
            "rtamt": rtamt_rate(name, x, args.repeats),
        }
        if args.memory_samples:
            row["memory"] = memory(name, args.memory_samples)
        rows.append(row)
        print(format_row(row), flush=True)
    print(f"\nrates by {args.clock} time (median of {args.repeats}); samples or stream-samples/s")
    print(table(rows))
    print("\nthe same runs by wall-clock time (median)")
    print(table(rows, key="wall_rates"))
    arithmetic_rows = [
        arithmetic(name, args.repeats) for name in args.arithmetic.split(",") if name
    ]
    if arithmetic_rows:
        print(f"\narithmetic atoms, by {args.clock} time (median of {args.repeats})")
        print(arithmetic_table(arithmetic_rows))
        print("\nthe same runs by wall-clock time (median)")
        print(arithmetic_table(arithmetic_rows, key="wall_rates"))
    payload = {
        "schema_version": 1,
        "command": command,
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_at_start": load_start,
            "load_average_at_end": os.getloadavg(),
        },
        # (whether ``update`` took the C path: where it cannot be built, both columns are Python)
        "native_update": native_update.native_module() is not None,
        "samples": SAMPLES,
        "repeats": args.repeats,
        "clock": args.clock,
        "wall_seconds_of_each_timing": WALL,
        "rows": rows,
        "arithmetic_rows": arithmetic_rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(payload, indent=1) + "\n", overwrite=True)
    print(f"\nwrote {args.out}")
    print(f"rerun with: {command}")
    return 0


def format_row(row: dict) -> str:
    rates = row["ours"]["rates"]
    return f"{row['formula']}: " + ", ".join(f"{k} {v / 1e6:.3f} M/s" for k, v in rates.items())


def _rate(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value / 1e6:.2f} M/s" if value >= 1e5 else f"{value:,.0f}/s"


def table(rows: list[dict], key: str = "rates") -> str:
    """Markdown table: our rates, the peers', and the ratios to both (``key``: which clock)."""
    lines = [
        "| formula | delay | ours update (floats / numpy scalars / over the arrays / keeping "
        "every verdict) | ours update, Python update | ours update block=1000 | "
        "ours chunks of 1000 | ours 1024 lockstep (block=1 / 64) | mstlo update | "
        "mstlo update_batch | rtamt update | chunked / mstlo batch | "
        "update / mstlo update (floats / numpy) | numpy / floats | update / rtamt | "
        "memory growth |",
        "|---" * 15 + "|",
    ]
    for row in rows:
        ours_rates = row["ours"][key]
        peer = row["mstlo"].get(key, {})
        rtamt_rates = row["rtamt"][key]
        ratio_batch = ours_rates["update_many_1000"] / peer["update_batch_1000"] if peer else None
        ratio_update = ours_rates["update"] / peer["update"] if peer else None
        ratio_numpy = ours_rates["update_numpy"] / peer["update"] if peer else None
        mem = row.get("memory")
        growth = (
            f"{mem['rss_mib_growth_after_warmup']:.1f} MiB over {mem['samples']:.0e}"
            if mem
            else "-"
        )
        lines.append(
            f"| `{row['text']}` | {row['ours']['delay']:g} | {_rate(ours_rates['update'])} / "
            f"{_rate(ours_rates['update_numpy'])} / {_rate(ours_rates['update_numpy_arrays'])} / "
            f"{_rate(ours_rates['update_keeping'])} | {_rate(ours_rates.get('update_python'))} | "
            f"{_rate(ours_rates['update_block1000'])} | {_rate(ours_rates['update_many_1000'])} | "
            f"{_rate(ours_rates['lockstep_1024'])} / "
            f"{_rate(ours_rates['lockstep_1024_block64'])} | "
            f"{_rate(peer.get('update'))} | {_rate(peer.get('update_batch_1000'))} | "
            f"{_rate(rtamt_rates['update'])} | "
            f"{ratio_batch:.1f}x | {ratio_update:.2f}x / {ratio_numpy:.2f}x | "
            f"{ours_rates['update_numpy'] / ours_rates['update']:.2f}x | "
            f"{ours_rates['update'] / rtamt_rates['update']:.1f}x | {growth} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
