"""Robustness benchmark: the fast engine against the reference engine, peers and a numpy floor.

Times the full robustness signal and the value at t = 0 of

    F1  G[0,w] (x > 0)            F2  F[0,w] (x > 0)
    F3  (x > 0) U[0,w] (y > 0)    F4  G[0,w] F[0,10] (x > 0)

at n in {10^3, ..., 10^6} samples (1 Hz) and w in {10, 1000} samples, for ours
(``compile_formula``), the reference engine (small n only), rtamt (discrete time), stlrom,
tltk-mtl, metric-temporal-logic and ``scipy.ndimage`` min/max filters; then the FRARL safety
specs on a batch of 10,000 traces x 500 samples, and the set-predicate distance on 10^5 points.
Every peer value is checked against ours under the matching semantics (rtamt: non-strict
until; stlrom with piecewise-constant interpolation and mtl: inclusive until) and reported as
``wrong`` instead of a time when it differs. Each time is the median of ``--repeats`` runs.

Peers run in subprocess workers under their own interpreters (``.peers/<name>/bin/python``:
see benchmarks/README.md for how to build them), so this file also runs as a worker under
Python 3.8 (tltk-mtl) and imports mtlfalsify only in the parent.

Usage::

    .venv/bin/python benchmarks/robustness.py [--quick] [--out PATH] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "robustness.json"
PEERS_DIR = ROOT / ".peers"
FORMULAS = ("F1", "F2", "F3", "F4")
WINDOWS = (10, 1000)
#: A peer case predicted to take longer than this per run is skipped (seconds).
MAX_RUN_SECONDS = 60.0
#: A worker process is killed after this long (seconds).
WORKER_TIMEOUT = 600.0
#: A run longer than this is not repeated: its noise is far below the differences shown.
SLOW_RUN_SECONDS = 10.0

OURS_TEXT = {
    "F1": "G[0,{w}] (x > 0)",
    "F2": "F[0,{w}] (x > 0)",
    "F3": "(x > 0) U[0,{w}] (y > 0)",
    "F4": "G[0,{w}] F[0,{inner}] (x > 0)",
}
RTAMT_TEXT = {
    "F1": "always[0,{w}](x > 0)",
    "F2": "eventually[0,{w}](x > 0)",
    "F3": "(x > 0) until[0,{w}] (y > 0)",
    "F4": "always[0,{w}](eventually[0,10](x > 0))",
}
STLROM_TEXT = {
    "F1": "alw_[0,{w}] (x[t] > 0)",
    "F2": "ev_[0,{w}] (x[t] > 0)",
    "F3": "(x[t] > 0) until_[0,{w}] (y[t] > 0)",
    "F4": "alw_[0,{w}] (ev_[0,10] (x[t] > 0))",
}
#: mtl has atomic propositions only: ``a`` carries the robustness of ``x > 0`` (= x), ``b`` y.
MTL_TEXT = {
    "F1": "G[0,{w}](a)",
    "F2": "F[0,{w}](a)",
    "F3": "(a U[0,{w}] b)",
    "F4": "G[0,{w}](F[0,10](a))",
}
#: The until variant of ours each peer's semantics matches (architecture.md).
PEER_UNTIL = {
    "rtamt": "non-strict",
    "stlrom": "inclusive",
    "mtl": "inclusive",
    "tltk": "non-strict",
}
#: Peers whose robustness is undefined (dense time) where a window runs past the trace end:
#: they are checked on the samples whose windows lie inside the trace.
INTERIOR_ONLY = ("stlrom", "mtl")


# --------------------------------------------------------------------------- timing


def median_time(run, repeats, prepare=None):
    """Median wall time of ``run(prepare())`` over ``repeats`` calls, and the last result.

    ``prepare`` (untimed) builds fresh state for each call. A first call slower than
    ``SLOW_RUN_SECONDS`` is not repeated.
    """
    times = []
    result = None
    for _ in range(repeats):
        state = prepare() if prepare is not None else None
        start = time.perf_counter()
        result = run(state)
        times.append(time.perf_counter() - start)
        if times[0] > SLOW_RUN_SECONDS:
            break
    return statistics.median(times), result


# --------------------------------------------------------------------------- peer workers
# These run in the peers' interpreters (Python 3.8 for tltk-mtl): numpy and the peer only.


def worker_rtamt(job, x, y, repeats):
    """Rtamt's discrete-time offline monitor; it returns the whole signal, so t0 = full."""
    import rtamt

    text = RTAMT_TEXT[job["formula"]].format(w=job["w"])
    n = x.size
    dataset = {"time": list(range(n)), "x": x.tolist(), "y": y.tolist()}

    def prepare():
        spec = rtamt.StlDiscreteTimeOfflineSpecification()
        spec.declare_var("x", "float")
        spec.declare_var("y", "float")
        spec.spec = text
        spec.parse()
        return spec

    seconds, result = median_time(lambda spec: spec.evaluate(dataset), repeats, prepare)
    values = np.array([value for _, value in result], dtype=np.float64)
    return {"full": seconds, "t0": seconds}, values, values[0]


def worker_stlrom(job, x, y, repeats):
    """Stlrom with piecewise-constant ('PREVIOUS') interpolation; load time reported apart."""
    import stlrom

    text = STLROM_TEXT[job["formula"]].format(w=job["w"])
    n = x.size
    driver = stlrom.STLDriver()
    if not driver.parse_string("signal x, y\nphi := " + text + "\n"):
        raise RuntimeError("stlrom did not parse " + text)
    driver.set_interpol("PREVIOUS")
    start = time.perf_counter()
    for i in range(n):
        driver.add_sample([float(i), float(x[i]), float(y[i])])
    load = time.perf_counter() - start

    def prepare():
        monitor = driver.get_monitor("phi")
        monitor.set_interpol("PREVIOUS")
        return monitor

    end = float(n - 1)
    full, monitor = median_time(lambda m: (m.eval_rob(0.0, end), m)[1], repeats, prepare)
    samples = monitor.get_signal().get_samples_list()
    starts = np.array([s.time for s in samples])
    level = np.array([s.value for s in samples])
    slope = np.array([s.derivative for s in samples])
    grid = np.arange(n, dtype=np.float64)
    piece = np.searchsorted(starts, grid, side="right") - 1
    values = level[piece] + slope[piece] * (grid - starts[piece])
    t0, first = median_time(lambda m: m.eval_rob(), repeats, prepare)
    return {"full": full, "t0": t0, "load": load}, values, first


def worker_mtl(job, x, y, repeats):
    """Metric-temporal-logic (pure Python); ``a`` and ``b`` carry the predicates' values.

    Its ``time=0`` evaluation builds the whole signal too (measured: the same cost), so the
    value at t = 0 is read from the one timed call.
    """
    import mtl

    phi = mtl.parse(MTL_TEXT[job["formula"]].format(w=job["w"]))
    n = x.size
    data = {"a": [(i, float(x[i])) for i in range(n)], "b": [(i, float(y[i])) for i in range(n)]}
    full, signal = median_time(lambda _: phi(data, quantitative=True, time=None), repeats)
    starts = np.array([t for t, _ in signal], dtype=np.float64)
    level = np.array([v for _, v in signal], dtype=np.float64)
    piece = np.searchsorted(starts, np.arange(n, dtype=np.float64), side="right") - 1
    return {"full": full, "t0": full}, level[piece], level[piece][0]


def worker_tltk(job, x, y, repeats):
    """tltk-mtl (float32, threaded kernels, its defaults); it returns the value at t = 0 only."""
    import tltk_mtl as tltk

    w = job["w"]
    formula = job["formula"]
    stamps = np.arange(x.size, dtype=np.float32)
    traces = {"x": x, "y": y}

    def prepare():
        px = tltk.Predicate("x", -1.0, 0.0)  # robustness 0 - (-1) x = x, i.e. of x > 0
        py = tltk.Predicate("y", -1.0, 0.0)
        if formula == "F1":
            return tltk.Global(0, w, px)
        if formula == "F2":
            return tltk.Finally(0, w, px)
        if formula == "F3":
            return tltk.Until(0, w, px, py)
        return tltk.Global(0, w, tltk.Finally(0, 10, px))

    t0, phi = median_time(lambda f: (f.eval_interval(traces, stamps), f)[1], repeats, prepare)
    return {"t0": t0}, None, float(phi.robustness)


WORKERS = {"rtamt": worker_rtamt, "stlrom": worker_stlrom, "mtl": worker_mtl, "tltk": worker_tltk}


def worker_main(peer, job_path):
    """Run one peer case from a job file; write timings (JSON) and values (.npy) beside it."""
    job = json.loads(Path(job_path).read_text())
    data = np.load(job["data"])
    x, y = data["x"][: job["n"]], data["y"][: job["n"]]
    seconds, values, first = WORKERS[peer](job, x, y, job["repeats"])
    if values is not None:
        np.save(job["values"], np.asarray(values, dtype=np.float64))
    out = {"seconds": seconds, "t0_value": float(first), "has_signal": values is not None}
    Path(job["result"]).write_text(json.dumps(out))


# --------------------------------------------------------------------------- the parent


def peer_python(peer):
    """The interpreter a peer runs under, or None with the reason it is unavailable."""
    if peer == "rtamt":
        try:
            import rtamt  # noqa: F401
        except ImportError:
            return None, "rtamt is not installed in this interpreter"
        return sys.executable, ""
    python = PEERS_DIR / peer / "bin" / "python"
    if not python.exists():
        return None, f"not installed: no {python.relative_to(ROOT)} (see benchmarks/README.md)"
    return str(python), ""


def run_worker(peer, python, job, workdir):
    """Run a worker subprocess for one case; return its result dict and values (or None)."""
    stem = f"{peer}-{job['formula']}-{job['w']}-{job['n']}"
    job = dict(job, result=str(workdir / f"{stem}.json"), values=str(workdir / f"{stem}.npy"))
    job_path = workdir / f"{stem}.job.json"
    job_path.write_text(json.dumps(job))
    command = [python, str(Path(__file__).resolve()), "--worker", peer, "--job", str(job_path)]
    env = dict(os.environ, PYTHONWARNINGS="ignore", OMP_NUM_THREADS="1")
    completed = subprocess.run(
        command, capture_output=True, text=True, timeout=WORKER_TIMEOUT, env=env, check=False
    )
    if completed.returncode != 0:
        tail = (completed.stderr or completed.stdout).strip().splitlines()[-1:]
        raise RuntimeError(f"worker failed: {tail[0] if tail else completed.returncode}")
    result = json.loads(Path(job["result"]).read_text())
    values = np.load(job["values"]) if result["has_signal"] else None
    return result, values


def compare(values, expected, *, float32=False):
    """Return None when ``values`` equal ``expected`` (exactly, up to float32 input), else why."""
    values = np.asarray(values, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    if values.shape != expected.shape:
        return f"shape {values.shape} != {expected.shape}"
    if float32:
        expected = expected.astype(np.float32).astype(np.float64)
    same = (values == expected) | (np.isclose(values, expected, rtol=1e-12, atol=1e-12))
    if same.all():
        return None
    first = int(np.argmin(same))
    return f"differs at t={first}: {values.flat[first]!r} vs ours {expected.flat[first]!r}"


class Benchmark:
    """Runs every case, keeps the rows, and predicts peer costs to skip hopeless cases."""

    def __init__(self, sizes, repeats, data_path, workdir):
        self.sizes = sizes
        self.repeats = repeats
        self.data_path = data_path
        self.workdir = workdir
        data = np.load(data_path)
        self.x, self.y = data["x"], data["y"]
        self.rows = []
        self.monitors = {}
        self.measured = {}  # (tool, formula, w) -> (n, seconds per run), the largest n so far

    def ours(self, formula, w, until="strict", inner=10):
        """The compiled monitor of ``formula`` with window ``w`` (cached)."""
        from mtlfalsify.semantics.robustness import compile_formula
        from mtlfalsify.syntax import parse_formula

        key = (formula, w, until, inner)
        if key not in self.monitors:
            text = OURS_TEXT[formula].format(w=w, inner=inner)
            self.monitors[key] = compile_formula(parse_formula(text), until=until)
        return self.monitors[key]

    def trace(self, n):
        """The first ``n`` samples of the benchmark signals, at 1 Hz."""
        from mtlfalsify.trace import Trace

        return Trace(np.arange(n, dtype=np.float64), {"x": self.x[:n], "y": self.y[:n]})

    def run(self, peers, formulas):
        """Run every formula, window and size; rows are kept and printed as they finish."""
        for formula in formulas:
            for w in WINDOWS:
                for n in self.sizes:
                    row = self.run_case(formula, w, n, peers)
                    self.rows.append(row)
                    print_progress(row)

    def run_case(self, formula, w, n, peers):
        """Time ours (full signal; t0 on the horizon prefix), the reference, floor and peers."""
        trace = self.trace(n)
        monitor = self.ours(formula, w)
        full, signal = median_time(lambda _: monitor.robustness_signal(trace), self.repeats)
        # The value at t = 0 only reads the samples within the formula's horizon, so ours is
        # also timed on that prefix (what a caller wanting one value passes); same value.
        prefix = self.trace(min(n, horizon(formula, w) + 1))
        t0, first = median_time(lambda _: monitor.robustness_signal(prefix)[0], self.repeats)
        if first != signal[0]:
            raise AssertionError(f"{formula} w={w} n={n}: the horizon prefix changed rho(0)")
        cells = {"ours": {"status": "ok", "full": full, "t0": t0}}
        if "reference" in peers:
            cells["reference"] = self.reference_cell(formula, w, n, trace, signal)
        cells["scipy"] = self.floor_cell(formula, w, n, signal)
        for peer in peers:
            if peer != "reference":
                cells[peer] = self.peer_cell(peer, formula, w, n)
        return {"formula": formula, "w": w, "n": n, "cells": cells}

    def predicted(self, tool, formula, w, n, quadratic=False, n_power=1):
        """Seconds per run predicted from a smaller n (as n^n_power; w^2 if ``quadratic``)."""
        if (tool, formula, w) in self.measured:
            n0, seconds = self.measured[(tool, formula, w)]
            return seconds * (n / n0) ** n_power
        if quadratic and (tool, formula, 10) in self.measured:
            n0, seconds = self.measured[(tool, formula, 10)]
            return seconds * (n / n0) * (min(w, n) / min(10, n)) ** 2
        return None

    def reference_cell(self, formula, w, n, trace, signal):
        """The reference engine (the naive baseline); it must equal ours bit for bit."""
        from mtlfalsify.semantics import reference

        guess = self.predicted("reference", formula, w, n, n_power=2)  # measured: ~n^2
        if n > 10**4 or (guess is not None and guess > 20.0):
            return {"status": "skip", "note": "reference engine: timed while a run takes < 20 s"}
        formula_ast = self.ours(formula, w).formula
        seconds, values = median_time(
            lambda _: reference.robustness_signal(formula_ast, trace), self.repeats
        )
        self.measured[("reference", formula, w)] = (n, seconds)
        problem = compare(values, signal)
        if problem:
            return {"status": "wrong", "note": problem}
        return {"status": "ok", "full": seconds, "t0": seconds}

    def floor_cell(self, formula, w, n, signal):
        """The numpy/scipy floor: sliding min/max filters, no formula machinery at all."""
        from scipy.ndimage import maximum_filter1d, minimum_filter1d

        x = self.x[:n]

        def window(values, size, reduce, fill):
            # scipy's window at i is [i - size // 2 - origin, ...]; origin -(size // 2) gives
            # [i, i + size - 1], padded past the end with the identity (window truncation).
            return reduce(values, size, mode="constant", cval=fill, origin=-(size // 2))

        if formula == "F3":
            return {"status": "n/a", "note": "no until filter in scipy"}
        if w + 1 > n:
            return {"status": "n/a", "note": "window longer than the trace"}

        def run(_):
            robustness = x - 0.0  # the predicate x > 0
            if formula == "F1":
                return window(robustness, w + 1, minimum_filter1d, np.inf)
            if formula == "F2":
                return window(robustness, w + 1, maximum_filter1d, -np.inf)
            inner = window(robustness, 11, maximum_filter1d, -np.inf)
            return window(inner, w + 1, minimum_filter1d, np.inf)

        seconds, values = median_time(run, self.repeats)
        problem = compare(values, signal)
        if problem:
            return {"status": "wrong", "note": problem}
        return {"status": "ok", "full": seconds}

    def peer_cell(self, peer, formula, w, n):
        """Time a peer in its worker, unless predicted too slow, and check its values."""
        python, reason = peer_python(peer)
        if python is None:
            return {"status": "not installed", "note": reason}
        if peer == "mtl" and n > 10**3:
            return {"status": "skip", "note": "pure Python, 10-130 s per run at n = 10^3"}
        if peer == "mtl" and horizon(formula, w) >= n:
            return {"status": "skip", "note": "every window runs past the trace end"}
        quadratic = peer == "rtamt" and formula == "F3"  # O(n w^2) bounded until (rtamt #199)
        guess = self.predicted(peer, formula, w, n, quadratic)
        if guess is not None and guess > MAX_RUN_SECONDS:
            why = " (O(n w^2) bounded until)" if quadratic else ""
            return {"status": "skip", "note": f"predicted {guess:.0f} s per run{why}"}
        job = {"formula": formula, "w": w, "n": n, "repeats": self.repeats}
        job["data"] = str(self.data_path)
        try:
            result, values = run_worker(peer, python, job, self.workdir)
        except subprocess.TimeoutExpired:
            return {"status": "timeout", "note": f"worker ran over {WORKER_TIMEOUT:.0f} s"}
        except RuntimeError as error:
            return {"status": "error", "note": str(error)}
        self.measured[(peer, formula, w)] = (n, max(result["seconds"].values()))
        return self.check_peer(peer, formula, w, n, result, values)

    def check_peer(self, peer, formula, w, n, result, values):
        """Compare a peer's values with ours under its semantics; say what explains a miss."""
        cell = {"status": "ok", **result["seconds"]}
        checked = n - horizon(formula, w) if peer in INTERIOR_ONLY else n
        if checked <= 0:
            cell["status"] = "n/c"
            cell["note"] = "every window runs past the trace end (undefined in dense time)"
            return cell
        if checked < n:
            cell["checked_samples"] = checked
        expected = self.ours(formula, w, PEER_UNTIL[peer]).robustness_signal(self.trace(n))
        problem = self.mismatch(peer, values, result["t0_value"], expected, checked)
        if problem:
            cell["status"] = "wrong"
            cell["note"] = problem
            cell["matches"] = [
                label
                for label, monitor in self.alternatives(formula, w)
                if not self.mismatch(
                    peer,
                    values,
                    result["t0_value"],
                    monitor.robustness_signal(self.trace(n)),
                    checked,
                )
            ]
        return cell

    def mismatch(self, peer, values, first, expected, checked):
        """Why a peer's signal (first ``checked`` samples) or t0 value differ, or None."""
        float32 = peer == "tltk"
        if values is not None:
            problem = compare(values[:checked], expected[:checked], float32=float32)
            if problem:
                return "signal " + problem
        problem = compare(first, expected[0], float32=float32)
        return "t0 " + problem if problem else None

    def alternatives(self, formula, w):
        """Other semantics a peer might implement: until variants, half-open windows."""
        if formula == "F3":
            for until in ("strict", "non-strict", "inclusive"):
                yield f"ours with until={until!r}", self.ours(formula, w, until)
        label = "ours with half-open windows [a, b) (at 1 Hz: [a, b - 1])"
        yield label, self.ours(formula, w - 1, PEER_UNTIL["mtl"], inner=9)


def horizon(formula, w):
    """How far past t the formula reads: its windows' upper bounds added up."""
    return w + (10 if formula == "F4" else 0)


# --------------------------------------------------------------------------- batched, sets

BATCHED_SPECS = {
    "safe": (
        "G (gap > 0 & v_ego >= 0)",
        "always((gap > 0) and (v_ego >= 0))",
    ),
    "safe_distance": (
        "G (gap >= (v_ego^2 - v_lead^2)/20 + 0.3*v_ego)",
        "always(gap >= (v_ego*v_ego - v_lead*v_lead)/20 + 0.3*v_ego)",
    ),
}


def batched_signals(batch, samples, seed):
    """Car-following traces: smooth random speeds, the gap integrating their difference."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    v_lead = np.clip(20 + np.cumsum(rng.normal(0, 0.3, (batch, samples)), axis=1), 0, None)
    v_ego = np.clip(20 + np.cumsum(rng.normal(0, 0.3, (batch, samples)), axis=1), 0, None)
    gap = 30 + np.cumsum((v_lead - v_ego) * dt, axis=1)
    times = np.arange(samples) * dt
    return times, {"gap": gap, "v_ego": v_ego, "v_lead": v_lead}


def batched_floor(name, signals):
    """The numpy floor: the predicate's robustness, then its minimum over time."""
    gap, v_ego, v_lead = signals["gap"], signals["v_ego"], signals["v_lead"]
    if name == "safe":
        return np.minimum(gap, v_ego).min(axis=1)
    return (gap - ((v_ego**2 - v_lead**2) / 20 + 0.3 * v_ego)).min(axis=1)


def run_batched(repeats, batch, samples, subset):
    """Time the FRARL safety specs on a (batch, samples) trace; rtamt on a subset, scaled."""
    from mtlfalsify.semantics.robustness import compile_formula
    from mtlfalsify.syntax import parse_formula
    from mtlfalsify.trace import Trace

    times, signals = batched_signals(batch, samples, seed=7)
    start = time.perf_counter()
    trace = Trace(times, signals)
    build = time.perf_counter() - start
    rows = []
    for name, (ours_text, rtamt_text) in BATCHED_SPECS.items():
        monitor = compile_formula(parse_formula(ours_text))
        seconds, values = median_time(
            lambda _, m=monitor: m.robustness_signal(trace)[:, 0], repeats
        )
        floor_seconds, floor = median_time(
            lambda _, spec=name: batched_floor(spec, signals), repeats
        )
        row = {"spec": name, "text": ours_text, "batch": batch, "samples": samples}
        row["ours"] = seconds
        row["trace_construction"] = build
        row["numpy_floor"] = floor_seconds
        row["numpy_floor_check"] = compare(floor, values) or "ok"
        row["rtamt"] = rtamt_loop(rtamt_text, signals, subset, values, repeats)
        rows.append(row)
        print(
            f"batched {name}: ours {seconds:.4f} s, numpy floor {floor_seconds:.4f} s, "
            f"rtamt {row['rtamt'].get('extrapolated', row['rtamt'].get('status'))}"
        )
    return rows


def rtamt_loop(text, signals, subset, expected, repeats):
    """Rtamt evaluated trace by trace on ``subset`` traces, extrapolated to the whole batch.

    The spec is parsed once (untimed) and reused: its offline ``evaluate`` starts afresh on
    each dataset (checked: the values equal ours).
    """
    try:
        import rtamt
    except ImportError:
        return {"status": "not installed"}
    batch, samples = signals["gap"].shape
    datasets = [
        {"time": list(range(samples)), **{k: v[i].tolist() for k, v in signals.items()}}
        for i in range(subset)
    ]
    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for name in signals:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.parse()

    def loop(_):
        return np.array([spec.evaluate(dataset)[0][1] for dataset in datasets])

    seconds, firsts = median_time(loop, repeats)
    problem = compare(firsts, expected[:subset])
    cell = {"subset": subset, "subset_seconds": seconds, "extrapolated": seconds * batch / subset}
    cell["status"] = "wrong" if problem else "ok (Python loop over traces, extrapolated)"
    if problem:
        cell["note"] = problem
    return cell


def run_sets(repeats, points):
    """Time the signed distance to a few sets on ``points`` random points."""
    from mtlfalsify.semantics.sets import signed_distance, validate_region
    from mtlfalsify.syntax.ast import Ball, Box, Polytope

    rng = np.random.default_rng(3)
    cube = np.vstack([np.eye(4), -np.eye(4)])
    random_rows = rng.normal(size=(8, 4))
    regions = {
        "box k=2": Box(lo=(-np.inf, 0.0), hi=(np.inf, 2.0)),
        "ball k=3": Ball(center=(0.0, 0.0, 0.0), radius=1.0),
        "triangle k=2": Polytope(A=((-1.0, 0.0), (0.0, -1.0), (1.0, 1.0)), b=(0.0, 0.0, 2.0)),
        "cube as polytope k=4 (m=8)": Polytope(A=tuple(map(tuple, cube)), b=(1.0,) * 8),
        "random polytope k=4 (m=8)": Polytope(
            A=tuple(map(tuple, random_rows)), b=tuple(rng.random(8) + 0.1)
        ),
    }
    rows = []
    for name, region in regions.items():
        cloud = rng.normal(size=(points, validate_region(region))) * 3
        signed_distance(region, cloud[:10])  # validation and face enumeration, once per set
        seconds, values = median_time(lambda _, r=region, c=cloud: signed_distance(r, c), repeats)
        outside = float((values < 0).mean())
        rows.append({"set": name, "points": points, "seconds": seconds, "outside": outside})
        print(f"sets {name}: {seconds:.4f} s for {points} points ({outside:.0%} outside)")
    return rows


# --------------------------------------------------------------------------- report

TOOLS = ("ours", "reference", "rtamt", "stlrom", "tltk", "mtl", "scipy")


def cell_text(cell, mode):
    """A table cell: seconds, or the status (wrong, skip, n/a, ...) when there is no time."""
    if cell["status"] == "ok":
        return f"{cell[mode]:.4f}" if mode in cell else "n/a"
    return cell["status"]


def print_progress(row):
    cells = " ".join(f"{tool}={cell_text(row['cells'][tool], 'full')}" for tool in row["cells"])
    print(f"  {row['formula']} w={row['w']} n={row['n']}: {cells}", flush=True)


def table(rows, mode):
    """Text table of one mode (full signal or t0) with one column per tool."""
    tools = [tool for tool in TOOLS if any(tool in row["cells"] for row in rows)]
    header = f"{'formula':8}{'w':>6}{'n':>9}" + "".join(f"{tool:>12}" for tool in tools)
    lines = [header, "-" * len(header)]
    for row in rows:
        cells = "".join(
            f"{cell_text(row['cells'][tool], mode) if tool in row['cells'] else '-':>12}"
            for tool in tools
        )
        lines.append(f"{row['formula']:8}{row['w']:>6}{row['n']:>9}{cells}")
    return "\n".join(lines)


def ratios(rows, n):
    """Ours / peer for the full signal at ``n`` samples, for every peer with a correct time."""
    lines = [f"ours / peer (full signal, n = {n}; < 1 means ours is faster)"]
    for row in rows:
        if row["n"] != n:
            continue
        ours = row["cells"]["ours"]["full"]
        parts = []
        for tool, cell in row["cells"].items():
            if tool != "ours" and cell["status"] == "ok" and "full" in cell:
                parts.append(f"{tool} {ours / cell['full']:.3g}")
        lines.append(f"  {row['formula']} w={row['w']}: " + (", ".join(parts) or "no peer"))
    return "\n".join(lines)


def markdown(payload):
    """A results file as Markdown tables: full signal, t0, ratios at the largest n, extras."""
    rows = payload["rows"]
    tools = [tool for tool in TOOLS if any(tool in row["cells"] for row in rows)]
    out = []
    for mode, title in (("full", "Full robustness signal"), ("t0", "Value at t = 0")):
        out += [f"#### {title} (seconds)", "", "| formula | w | n | " + " | ".join(tools) + " |"]
        out.append("|---|---:|---:|" + "---:|" * len(tools))
        for row in rows:
            cells = [
                cell_text(row["cells"][tool], mode) if tool in row["cells"] else "-"
                for tool in tools
            ]
            out.append(
                f"| {row['formula']} | {row['w']} | {row['n']:.0e} | " + " | ".join(cells) + " |"
            )
        out.append("")
    largest = max(row["n"] for row in rows)
    peers = [tool for tool in tools if tool != "ours"]
    out += [f"#### ours / peer, full signal, n = {largest:.0e} (< 1: ours is faster)", ""]
    out.append("| formula | w | ours (s) | " + " | ".join(peers) + " |")
    out.append("|---|---:|---:|" + "---:|" * len(peers))
    for row in rows:
        if row["n"] != largest:
            continue
        ours = row["cells"]["ours"]["full"]
        ratios_text = []
        for tool in peers:
            cell = row["cells"].get(tool, {"status": "-"})
            ok = cell["status"] == "ok"
            ratios_text.append(
                f"{ours / cell['full']:.3g}"
                if ok and "full" in cell
                else cell_text(cell, "full")
                if cell["status"] != "-"
                else "-"
            )
        out.append(
            f"| {row['formula']} | {row['w']} | {ours:.4f} | " + " | ".join(ratios_text) + " |"
        )
    if payload.get("batched"):
        out += ["", "#### Batched (seconds)", ""]
        out.append("| spec | B x T | ours | numpy floor | rtamt loop (extrapolated) |")
        out.append("|---|---|---:|---:|---:|")
        for row in payload["batched"]:
            rtamt = row["rtamt"]
            loop = f"{rtamt['extrapolated']:.1f}" if "extrapolated" in rtamt else rtamt["status"]
            out.append(
                f"| `{row['text']}` | {row['batch']} x {row['samples']} | {row['ours']:.4f} | "
                f"{row['numpy_floor']:.4f} | {loop} |"
            )
    if payload.get("sets"):
        out += ["", "#### signed_distance (seconds)", "", "| set | points | outside | seconds |"]
        out.append("|---|---:|---:|---:|")
        for row in payload["sets"]:
            outside = row.get("outside", row.get("outside_fraction", 0.0))
            out.append(f"| {row['set']} | {row['points']} | {outside:.0%} | {row['seconds']:.4f} |")
    return "\n".join(out)


def machine():
    """What the numbers were measured on."""
    model = "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    versions = {"python": platform.python_version(), "numpy": np.__version__}
    for peer in ("stlrom", "mtl", "tltk"):
        python = PEERS_DIR / peer / "bin" / "python"
        name = {"mtl": "metric-temporal-logic", "tltk": "tltk-mtl"}.get(peer, peer)
        if python.exists():
            probe = f"import importlib.metadata as m; print(m.version('{name}'))"
            out = subprocess.run([str(python), "-c", probe], capture_output=True, text=True)
            versions[name] = out.stdout.strip() or "unknown"
    try:
        import importlib.metadata

        versions["rtamt"] = importlib.metadata.version("rtamt")
        versions["scipy"] = importlib.metadata.version("scipy")
    except importlib.metadata.PackageNotFoundError:
        pass
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "load_average_at_start": os.getloadavg(),
        "versions": versions,
    }


def write_json(path, payload):
    """Write strict JSON (infinities as strings) through a temp file and os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(payload, indent=1, allow_nan=False, default=str)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(handle, "w") as stream:
        stream.write(text + "\n")
    os.replace(temporary, path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n up to 10^5 only")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON results file")
    parser.add_argument("--repeats", type=int, default=5, help="runs per timing (median)")
    parser.add_argument(
        "--peers", default="reference,rtamt,stlrom,tltk,mtl", help="comma-separated, or ''"
    )
    parser.add_argument("--report", type=Path, help="print a results file as Markdown; no run")
    parser.add_argument(
        "--sections", default="temporal,batched,sets", help="comma-separated subset to run"
    )
    parser.add_argument("--formulas", default=",".join(FORMULAS), help="comma-separated")
    parser.add_argument("--max-n", type=int, help="largest n (default 10^6, 10^5 with --quick)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--job", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker_main(args.worker, args.job)
        return 0
    if args.report:
        print(markdown(json.loads(args.report.read_text())))
        return 0
    largest = args.max_n or (10**5 if args.quick else 10**6)
    sizes = [n for n in (10**3, 10**4, 10**5, 10**6) if n <= largest]
    peers = [peer for peer in args.peers.split(",") if peer]
    command = shlex.join(
        [".venv/bin/python", "benchmarks/robustness.py", *(sys.argv[1:] if argv is None else argv)]
    )
    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load {info['load_average_at_start']}")
    rng = np.random.default_rng(2026)
    # float32-representable values, so tltk-mtl (float32 only) is not blamed for rounding.
    x = rng.normal(0.5, 1.0, sizes[-1]).astype(np.float32).astype(np.float64)
    y = rng.normal(-1.0, 1.0, sizes[-1]).astype(np.float32).astype(np.float64)
    with tempfile.TemporaryDirectory(prefix="mtl-bench-") as scratch:
        workdir = Path(scratch)
        data_path = workdir / "data.npz"
        np.savez(data_path, x=x, y=y)
        bench = Benchmark(sizes, args.repeats, data_path, workdir)
        started = time.perf_counter()
        sections = args.sections.split(",")
        if "temporal" in sections:
            bench.run(peers, [name for name in args.formulas.split(",") if name])
    batched = (
        run_batched(args.repeats, batch=10_000, samples=500, subset=50)
        if "batched" in sections
        else []
    )
    sets_rows = run_sets(args.repeats, points=10**5) if "sets" in sections else []
    elapsed = time.perf_counter() - started
    info["load_average_at_end"] = os.getloadavg()
    print("\nfull robustness signal (seconds, median of", args.repeats, "runs)")
    print(table(bench.rows, "full"))
    print("\nvalue at t = 0 (seconds)")
    print(table(bench.rows, "t0"))
    print()
    print(ratios(bench.rows, sizes[-1]))
    for row in bench.rows:
        for tool, cell in row["cells"].items():
            if cell["status"] in ("wrong", "error", "timeout"):
                where = f"{tool} {row['formula']} w={row['w']} n={row['n']}"
                print(f"  {cell['status']}: {where}: {cell.get('note', '')}")
    payload = {
        "schema_version": 1,
        "command": command,
        "machine": info,
        "repeats": args.repeats,
        "seconds_total": elapsed,
        "rows": bench.rows,
        "batched": batched,
        "sets": sets_rows,
    }
    write_json(args.out, payload)
    print(f"\nwrote {args.out}")
    print(f"rerun with: {command}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
