"""Differentiable robustness benchmark: the gradient falsifier and the torch monitor.

(a) On the committed FRARL/PPO policies (every ``results/study/runs/{ba,acc}_{frarl,ppo}/seed_*``
    unless ``--policies``; loaded by :func:`frarl.training.post.load_run_policy`, closed loop
    differentiated by the numba adjoint of :mod:`frarl.car_following.envs.adjoint`), per policy and
    falsifier
    seed: simulations and wall time to the first violation of the safety spec for ``gradient``
    (1 chain, ``--gradient-options``; a forward + backward pass and its numpy re-check count as
    one simulation) and ``cross-entropy`` (50 per round, ``--ce-budget``); then, at equal wall
    time, the best robustness each reaches without stopping in ``--depth-seconds`` (gradient
    with ``--depth-options``), read off their per-round histories, the median seconds of
    ``--depth-repeats`` interleaved runs (:func:`_equal_time`).
(b) Chasing cars CC1/CC2/CC5 (instance 1: pchip inputs) against zlscheck's mean simulations
    (8.8, 4.7, 2.0): ``gradient`` on :class:`~mtlfalsify.systems.chasing_cars_adjoint.
    DifferentiableChasingCars` with Adam (lr 0.1; exact, and log-sum-exp gradients with tau 0.3
    and patience 4) and with the projection-arc line search (``line_search`` 1, ``patience`` 1:
    one point per arc, from the bang-bang step down; every arc point counts), with scipy's
    L-BFGS-B (``optimizer`` lbfgsb, ``patience`` 1: a fresh run after an evaluation that does
    not improve), and
    ``cross-entropy``, in the same run, ``--cc-runs`` seeds each (from ``--cc-first-seed``); a
    run that does not falsify within its budget counts as its budget in the mean. The options
    are the same for the three specs.
(c) The FRARL safety spec ``G (!(gap <= 0) & !(v_ego < 0))`` on a (1024, 500) batch, forward +
    backward on CPU: ours (exact and logsumexp, float32 and float64) against stljax 1.1.3 in
    its own interpreter (``.peers/stljax/bin/python``), median of ``--repeats``.
(d) FRARL's adversary: one training round of :func:`frarl.counterexamples.
    collect_counterexamples` per committed policy (every ``--round-stride``-th) with each
    falsifier: verified counterexamples per second and their robustness (:func:`part_d`).
(e) FRARL's adversary during training: a short fine-tuning run of committed FRARL policies
    with each falsifier as the adversary, its rounds read off ``falsification_log.csv``
    (:func:`part_e`).

The machine is shared with other work while these run: quote medians, compare within a run.

Usage::

    .venv/bin/python benchmarks/differentiable.py [--quick] [--out PATH] [--parts a,b,c,d,e]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "differentiable.json"
STLJAX_PYTHON = ROOT / ".peers" / "stljax" / "bin" / "python"
ZLSCHECK = {"CC1": 8.8, "CC2": 4.7, "CC5": 2.0}
SAFETY = "G (!(gap <= 0) & !(v_ego < 0))"
#: The gradient falsifier's options for car following (a, d): Adam's first step of 1 moves
#: every coordinate with a nonzero gradient across the box (a corner in the descent direction);
#: logsumexp at temperature 3 mixes the gap and v_ego terms of eq. (9), whose exact min follows
#: only v_ego while the ego merely stops; restart after 2 steps without improvement.
CAR_FOLLOWING_OPTIONS = {
    "learning_rate": 1.0,
    "gradient": "logsumexp",
    "temperature": 3.0,
    "patience": 2,
}
#: The gradient falsifier's options for depth at equal wall time (a): cross-entropy-seeded
#: starts (its first 300 simulations are cross-entropy's own), then 1 chain polishes the best
#: sample with the projection-arc line search (12 points per arc, the first arc's largest step
#: 0.1, gradients of eq. (9)'s exact robustness, one forward + backward pass when it moves)
#: while cross-entropy keeps sampling alongside, 50 a round in the same batch, and hands the
#: chain every sample deeper than its best: a collision's depth is its step's gap overshoot, a
#: sawtooth in the inputs whose teeth (~1e-6 wide in the unit box) the arcs' small steps
#: descend (two arcs of 12 span 0.1 to 6e-9), and cross-entropy's breadth finds the deeper
#: teeth. The arcs take 12 of a round's 62 simulations, but their points run to the chain's
#: collision while cross-entropy's later samples crash early: in 6 s the runs finished 17-22
#: rounds on the FRARL policies, cross-entropy alone 17-26 (docs/differentiable.md (a)).
DEPTH_OPTIONS = {
    "init": "cross-entropy",
    "init_samples": 300,
    "chains": 1,
    "line_search": 12,
    "first_step": 0.1,
    "patience": 4,
    "gradient": "exact",
    "alongside": True,
}

STLJAX_WORKER = r"""
import json, statistics, sys, time
import numpy as np, jax, jax.numpy as jnp
from stljax.formula import Always, And, GreaterThan, Predicate
batch, n, repeats, method = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rng = np.random.default_rng(0)
gap = rng.uniform(-1, 30, (batch, n))
signal = jnp.asarray(np.stack([gap, rng.uniform(-1, 30, (batch, n))], -1))
spec = Always(And(GreaterThan(Predicate("gap", lambda x: x[..., 0]), 0.0),
                  GreaterThan(Predicate("v_ego", lambda x: x[..., 1]), 0.0)))
kwargs = {"approx_method": method, "temperature": 10.0} if method != "true" else {}
def loss(s):
    return jnp.sum(jax.vmap(lambda one: spec.robustness(one, **kwargs))(s))
grad = jax.jit(jax.value_and_grad(loss))
value, g = grad(signal)
g.block_until_ready()
times = []
for _ in range(repeats):
    start = time.perf_counter()
    value, g = grad(signal)
    g.block_until_ready()
    times.append(time.perf_counter() - start)
out = {"median_s": statistics.median(times), "value": float(value), "jax": jax.__version__}
print(json.dumps(out))
"""


def _policies(args: argparse.Namespace) -> list[str]:
    """The policy folders of (a) and (d): ``--policies``, or every committed seed."""
    if args.policies:
        return args.policies
    runs = ROOT / "results" / "study" / "runs"
    return [
        str(folder.relative_to(ROOT))
        for run in ("ba_frarl", "acc_frarl", "ba_ppo", "acc_ppo")
        for folder in sorted((runs / run).glob("seed_*"))
        if (folder / "model.zip").exists()
    ]


def _problem(folder: str) -> tuple:
    """A committed policy's falsification problem: config, closed loop, search space, spec."""
    from frarl.car_following.training.envs import closed_loop_system, search_space, spec_for
    from frarl.training.post import load_run_policy

    cfg, model = load_run_policy(ROOT / folder)
    system = closed_loop_system(model, cfg.system)
    if getattr(system, "mlp", None) is None:
        raise SystemExit(
            f"{folder}: the policy has no adjoint (frarl.car_following.envs.adjoint.read_mlp)"
        )
    return cfg, system, search_space(cfg.falsification), spec_for(cfg)


def part_a(args: argparse.Namespace) -> dict:
    """Simulations to falsification and depth at equal wall time on committed policies."""
    from mtlfalsify.falsify import falsify

    rows = []
    for folder in _policies(args):
        _, system, space, spec = _problem(folder)
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            row = {"policy": folder, "seed": seed}
            for method, options, budget in (
                ("gradient", args.gradient_options, args.gradient_budget),
                ("cross-entropy", {}, args.ce_budget),
            )[: 1 if args.gradient_only else 2]:
                r = falsify(
                    system, spec, space, method=method, budget=budget, seed=seed, options=options
                )
                row[method] = {
                    "falsified": r.falsified,
                    "simulations_to_falsification": r.simulations_to_falsification,
                    "robustness": r.robustness,
                    "wall_s": r.wall_time,
                }
            if args.gradient_only:
                rows.append(row)
                print(json.dumps(row), flush=True)
                continue
            row["equal_time"] = _equal_time(system, spec, space, seed, args)
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.gradient_only:
        return {"rows": rows, "summary": _summary_gradient(rows, args.gradient_budget)}
    return {"rows": rows, "summary": _summary_a(rows, args.gradient_budget)}


def _equal_time(system, spec, space, seed: int, args: argparse.Namespace) -> dict:
    """Depth at equal wall time: the best robustness each falsifier reaches in T seconds.

    Both run without stopping for ``--depth-seconds`` T (``max_time``; the budget
    ``--depth-budget`` only caps a run that would go on longer) and are read off their
    per-round histories at T: a falsifier's depth at T is its best robustness over the
    rounds finished by T. Both are deterministic per seed, so only their seconds vary
    between runs, and on a shared machine they vary a lot (the same 30 cross-entropy rounds
    took 6.1 s and 8.7 s back to back). The pair therefore runs ``--depth-repeats`` times,
    interleaved (gradient, cross-entropy, gradient, ...); every repeat's values must be the
    first's (else this is no benchmark of one falsifier), and a round counts as finished by
    T when the median of its repeats' elapsed times is. Each repeat's own verdict is kept
    beside it.
    """
    from mtlfalsify.falsify import falsify, make_falsifier

    seconds = args.depth_seconds
    deeps, ces, sampled = [], [], []
    for _ in range(args.depth_repeats):
        polisher = make_falsifier("gradient", args.depth_options, seed=seed)
        # the gradient's own samples after each round; the repeats' lists are equal (the
        # values are checked to be), but every repeat records so all pay the same callback
        samples: list[tuple[int, float]] = []
        common = {
            "seed": seed,
            "budget": args.depth_budget,
            "max_time": seconds,
            "stop_on_falsification": False,
        }
        deeps.append(
            falsify(
                system,
                spec,
                space,
                method=polisher,
                on_round=partial(_record_samples, polisher, samples),
                **common,
            ).history
        )
        ces.append(falsify(system, spec, space, method="cross-entropy", **common).history)
        sampled.append(samples)
    gradient = _within(deeps, seconds, args.depth_budget, "gradient")
    ce = _within(ces, seconds, args.depth_budget, "cross-entropy")
    count, sample_rho = sampled[0][len(gradient) - 1] if gradient else (0, None)
    return {
        "seconds": seconds,
        "gradient_robustness": gradient[-1].best_robustness if gradient else None,
        "gradient_simulations": gradient[-1].simulations if gradient else 0,
        "gradient_rounds": len(gradient),
        "gradient_samples": count,
        "gradient_samples_robustness": sample_rho,
        "cross_entropy_robustness": ce[-1].best_robustness if ce else None,
        "cross_entropy_simulations": ce[-1].simulations if ce else 0,
        "cross_entropy_rounds": len(ce),
        "repeat_at_least_as_deep": [
            _best_by(g, seconds) <= _best_by(c, seconds) for g, c in zip(deeps, ces, strict=True)
        ],
    }


def _record_samples(polisher, samples: list, _round) -> None:
    """``on_round``: append the gradient's own sample count and best after the round."""
    samples.append(polisher.sampled)


def _within(histories: list, seconds: float, budget: int, method: str) -> list:
    """The rounds of a repeated run whose median elapsed time is at most ``seconds``.

    Raises:
        SystemExit: The repeats' values differ (the falsifier is not deterministic), or a
            repeat stopped on its budget before ``seconds`` (raise ``--depth-budget``).
    """
    first = [(h.simulations, h.best_robustness) for h in histories[0]]
    for other in histories[1:]:
        n = min(len(first), len(other))
        if [(h.simulations, h.best_robustness) for h in other][:n] != first[:n]:
            raise SystemExit(f"{method} is not deterministic per seed: repeats differ")
    if any(h[-1].simulations >= budget and h[-1].elapsed < seconds for h in histories):
        raise SystemExit(f"{method} spent --depth-budget before --depth-seconds: raise it")
    rounds = min(len(h) for h in histories)
    elapsed = [statistics.median(h[i].elapsed for h in histories) for i in range(rounds)]
    return [r for r, t in zip(histories[0][:rounds], elapsed, strict=True) if t <= seconds]


def _best_by(history, seconds: float) -> float:
    """One run's best robustness over its rounds finished by ``seconds`` (inf if none)."""
    return min((h.best_robustness for h in history if h.elapsed <= seconds), default=math.inf)


def _summary_gradient(rows: list[dict], budget: int) -> dict:
    """The gradient's simulations to the first violation (``--gradient-only`` runs)."""
    counts = [r["gradient"]["simulations_to_falsification"] for r in rows]
    found = [n for n in counts if n is not None]
    return {
        "runs": len(rows),
        "gradient_falsified": len(found),
        "gradient_within_20": sum(1 for n in found if n <= 20),
        "gradient_median_simulations": statistics.median(found) if found else None,
        "gradient_max_simulations": max(found, default=None),
        "gradient_mean_simulations_charged": statistics.mean(n or budget for n in counts),
    }


def _summary_a(rows: list[dict], gradient_budget: int) -> dict:
    def sims(method: str) -> list[int]:
        return [r[method]["simulations_to_falsification"] for r in rows if r[method]["falsified"]]

    def median(values: list) -> float | None:
        return statistics.median(values) if values else None

    deeper = [
        r["equal_time"]["gradient_robustness"] <= r["equal_time"]["cross_entropy_robustness"]
        for r in rows
        if r["equal_time"]["cross_entropy_robustness"] is not None
    ]
    # runs the gradient did not falsify count as its budget (a lower bound on their cost)
    charged = [r["gradient"]["simulations_to_falsification"] or gradient_budget for r in rows]
    return {
        "runs": len(rows),
        "gradient_falsified": len(sims("gradient")),
        "cross_entropy_falsified": len(sims("cross-entropy")),
        "gradient_median_simulations": median(sims("gradient")),
        "gradient_mean_simulations_charged": statistics.mean(charged) if charged else None,
        "cross_entropy_median_simulations": median(sims("cross-entropy")),
        "gradient_within_20": sum(1 for n in sims("gradient") if n <= 20),
        "gradient_at_least_as_deep": f"{sum(deeper)}/{len(deeper)}",
        "gradient_at_least_as_deep_per_repeat": "{}/{}".format(
            sum(sum(r["equal_time"]["repeat_at_least_as_deep"]) for r in rows),
            sum(len(r["equal_time"]["repeat_at_least_as_deep"]) for r in rows),
        ),
        "gradient_deeper_than_its_samples": sum(
            1
            for r in rows
            if (w := r["equal_time"]["gradient_samples_robustness"]) is not None
            and r["equal_time"]["gradient_robustness"] < w
        ),
        "gradient_median_wall_s": median([r["gradient"]["wall_s"] for r in rows]),
        "cross_entropy_median_wall_s": median([r["cross-entropy"]["wall_s"] for r in rows]),
    }


def part_d(args: argparse.Namespace) -> dict:
    """FRARL's adversary: one training round (collect_counterexamples) per falsifier.

    The round of :class:`frarl.FrarlCallback` (``n_scenarios`` counterexamples, ``max_runs``
    runs) on each committed policy with cross-entropy at the runs' own budget and with the
    gradient (``--round-chains`` chains) at ``--gradient-budget``: verified counterexamples per
    second and their depth.
    """
    from frarl.counterexamples import collect_counterexamples

    rows = []
    for folder in _policies(args)[:: args.round_stride]:
        cfg, system, space, spec = _problem(folder)
        f = cfg.falsification
        row = {"policy": folder}
        for method, budget, options in (
            ("cross-entropy", f.budget, {}),
            (
                "gradient",
                args.gradient_budget,
                {**args.gradient_options, "chains": args.round_chains},
            ),
        ):
            _, rho, cost = collect_counterexamples(
                system, spec, space, n=f.n_scenarios, method=method, budget=budget,
                max_runs=f.max_runs, seed=0, options=options,
            )  # fmt: skip
            row[method] = {
                **cost,
                "per_second": cost["verified"] / cost["wall_time_s"],
                "mean_robustness": float(np.mean(rho)) if rho.size else None,
                "min_robustness": float(np.min(rho)) if rho.size else None,
            }
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {"rows": rows}


def part_e(args: argparse.Namespace) -> dict:
    """FRARL fine-tuning with each adversary: the rounds of a short training run per falsifier.

    From a committed FRARL policy (``init_model``), ``--tune-steps`` PPO steps with the run's
    own config, a falsification round every 2 iterations from the start, evaluation and
    intermediate checkpoints off; the same seed for both adversaries (same initial policy,
    same scenario stream), so the rounds differ only by the falsifier and what it fed back.
    """
    import tempfile

    import yaml

    from frarl.training.config import config_from_dict
    from frarl.training.trainer import train

    rows = []
    for folder in args.tune_policies:
        base = yaml.safe_load((ROOT / folder / "config.yaml").read_text())
        row = {"policy": folder}
        for method, budget, options in (
            ("cross-entropy", None, None),
            (
                "gradient",
                args.gradient_budget,
                {**args.gradient_options, "chains": args.round_chains},
            ),
        ):
            data = json.loads(json.dumps(base))  # a deep copy
            data.update(
                init_model=str(ROOT / folder / "model.zip"),
                total_steps=args.tune_steps,
                warmup_steps=0,
            )
            data["evaluation"]["every_steps"] = 0
            data["checkpoint"]["every_steps"] = 0
            f = data["falsification"]
            f.update(method=method, every_iterations=2, options=options)
            if budget is not None:
                f["budget"] = budget
            cfg = config_from_dict(data, where=f"{folder}/config.yaml")
            with tempfile.TemporaryDirectory() as tmp:
                started = time.perf_counter()
                run = train(cfg, Path(tmp) / "run", progress=False)
                elapsed = time.perf_counter() - started
                log = (run / "falsification_log.csv").read_text().splitlines()
            header = log[0].split(",")
            rounds = [
                dict(zip(header, map(float, line.split(",")), strict=True)) for line in log[1:]
            ]
            seconds = sum(r["wall_time_s"] for r in rounds)
            row[method] = {
                "rounds": rounds,
                "training_s": elapsed,
                "falsification_s": seconds,
                "verified": sum(r["verified"] for r in rounds),
                "simulations": sum(r["simulations"] for r in rounds),
                "per_second": sum(r["verified"] for r in rounds) / seconds,
                "mean_round_min_robustness": statistics.mean(r["min_robustness"] for r in rounds),
            }
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {"rows": rows}


def car_following_tables(result: dict) -> str:
    """Markdown tables of parts (a), (d), (e) of a result (what docs/differentiable.md quotes)."""

    def rho(value: float | None, digits: int = 3) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    def first(entry: dict) -> str:
        sims = entry["simulations_to_falsification"] if entry["falsified"] else "not found"
        return f"{sims} ({rho(entry['robustness'])}, {entry['wall_s']:.1f} s)"

    lines = []
    if "a" in result and all("equal_time" not in r for r in result["a"]["rows"]):
        lines += ["| policy | seed | gradient: sims to violation (rho, s) |", "|---|---|---|"]
    elif "a" in result:
        lines += [
            "| policy | seed | gradient: sims to violation (rho, s) | cross-entropy: sims "
            "(rho, s) | equal time, s | gradient best rho (sims) | its CE samples' best rho "
            "(samples) | CE best rho (sims) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in result["a"]["rows"]:
            if "equal_time" not in r:  # --gradient-only
                lines.append(f"| {r['policy']} | {r['seed']} | {first(r['gradient'])} |")
                continue
            e = r["equal_time"]
            lines.append(
                f"| {r['policy'].removeprefix('results/study/runs/')} | {r['seed']} "
                f"| {first(r['gradient'])} | {first(r['cross-entropy'])} "
                f"| {e.get('seconds', e.get('wall_s')):.1f} "  # wall_s: the older JSONs
                f"| {rho(e['gradient_robustness'], 4)} ({e['gradient_simulations']}) "
                f"| {rho(e.get('gradient_samples_robustness'), 4)} ({e.get('gradient_samples')}) "
                f"| {rho(e['cross_entropy_robustness'], 4)} ({e['cross_entropy_simulations']}) |"
            )
    if "d" in result:
        lines += [
            "",
            "| policy | falsifier | runs | simulations | verified | s | per s "
            "| mean rho | min rho |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in result["d"]["rows"]:
            for method in ("cross-entropy", "gradient"):
                c = r[method]
                lines.append(
                    f"| {r['policy'].removeprefix('results/study/runs/')} | {method} "
                    f"| {c['runs']} | {c['simulations']} | {c['verified']} "
                    f"| {c['wall_time_s']:.1f} | {c['per_second']:.2f} "
                    f"| {rho(c['mean_robustness'])} | {rho(c['min_robustness'])} |"
                )
    if "e" in result:
        lines += [
            "",
            "| policy | adversary | rounds | simulations | verified | falsification s | per s "
            "| mean of the rounds' min rho |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in result["e"]["rows"]:
            for method in ("cross-entropy", "gradient"):
                c = r[method]
                lines.append(
                    f"| {r['policy'].removeprefix('results/study/runs/')} | {method} "
                    f"| {len(c['rounds'])} | {c['simulations']:.0f} | {c['verified']:.0f} "
                    f"| {c['falsification_s']:.1f} | {c['per_second']:.2f} "
                    f"| {rho(c['mean_round_min_robustness'])} |"
                )
    return "\n".join(lines)


def part_b(args: argparse.Namespace) -> dict:
    """Mean simulations to falsify CC1, CC2, CC5: gradient vs cross-entropy vs zlscheck."""
    from mtlfalsify import load
    from mtlfalsify.falsify import falsify
    from mtlfalsify.systems.chasing_cars_adjoint import DifferentiableChasingCars

    system = DifferentiableChasingCars()
    space = system.default_search_space(instance=1)
    out = {}
    for name, reference in ZLSCHECK.items():
        spec = load(ROOT / "specs" / "arch" / f"{name}.mtl")
        row = {"zlscheck_mean_simulations": reference}
        for key, method, budget, options in (
            ("gradient", "gradient", args.cc_gradient_budget, {"learning_rate": 0.1}),
            (
                "gradient-line-search",
                "gradient",
                args.cc_gradient_budget,
                {"line_search": 1, "patience": 1},
            ),
            (
                "gradient-lbfgsb",
                "gradient",
                args.cc_gradient_budget,
                {"optimizer": "lbfgsb", "patience": 1},
            ),
            (
                "gradient-logsumexp",
                "gradient",
                args.cc_gradient_budget,
                {"learning_rate": 0.1, "gradient": "logsumexp", "temperature": 0.3, "patience": 4},
            ),
            ("cross-entropy", "cross-entropy", args.cc_ce_budget, {}),
        ):
            runs = [
                falsify(
                    system, spec, space, method=method, budget=budget, seed=seed, options=options
                )
                for seed in range(args.cc_first_seed, args.cc_first_seed + args.cc_runs)
            ]
            counts = [r.simulations_to_falsification or budget for r in runs]
            row[key] = {
                "options": options,
                "falsified": sum(r.falsified for r in runs),
                "runs": len(runs),
                "mean_simulations": statistics.mean(counts),
                "simulations": counts,
                "mean_wall_s": statistics.mean(r.wall_time for r in runs),
            }
        out[name] = row
        print(name, json.dumps(row), flush=True)
    methods = [k for k in next(iter(out.values())) if k != "zlscheck_mean_simulations"]
    print("spec | zlscheck | " + " | ".join(methods))
    for name, row in out.items():
        cells = [
            f"{row[m]['mean_simulations']:.1f} ({row[m]['falsified']}/{row[m]['runs']})"
            for m in methods
        ]
        print(f"{name} | {row['zlscheck_mean_simulations']} | " + " | ".join(cells))
    return out


def part_c(args: argparse.Namespace) -> dict:
    """Forward + backward of the safety spec on a (batch, n) batch: ours vs stljax."""
    import torch

    from mtlfalsify import parse
    from mtlfalsify.torch import TensorTrace, TorchMonitor

    torch.set_num_threads(1)
    batch, n = args.batch, args.samples
    rng = np.random.default_rng(0)
    gap0, v0 = rng.uniform(-1, 30, (batch, n)), rng.uniform(-1, 30, (batch, n))
    formula = parse(SAFETY).formula
    out = {"batch": batch, "samples": n, "spec": SAFETY, "ours": {}}
    for dtype in (torch.float64, torch.float32):
        for gradient in ("exact", "logsumexp"):
            monitor = TorchMonitor(formula, gradient=gradient, temperature=0.1)
            times = []
            for _ in range(args.repeats + 1):
                gap = torch.tensor(gap0, dtype=dtype, requires_grad=True)
                v = torch.tensor(v0, dtype=dtype, requires_grad=True)
                start = time.perf_counter()
                rho = monitor.robustness(TensorTrace(np.arange(n) * 0.04, {"gap": gap, "v_ego": v}))
                rho.sum().backward()
                times.append(time.perf_counter() - start)
            key = f"{gradient}/{str(dtype).removeprefix('torch.')}"
            out["ours"][key] = {
                "median_s": statistics.median(times[1:]),
                "value": float(rho.detach().sum()),
            }
            print(key, out["ours"][key], flush=True)
    out["stljax"] = {}
    for method in ("true", "logsumexp"):
        out["stljax"][method] = _stljax(batch, n, args.repeats, method)
    print("stljax", out["stljax"], flush=True)
    return out


def _stljax(batch: int, n: int, repeats: int, method: str) -> dict:
    """Time stljax's forward + backward in its own interpreter (jit-compiled first)."""
    if not STLJAX_PYTHON.exists():
        return {"error": f"not installed at {STLJAX_PYTHON}"}
    command = [str(STLJAX_PYTHON), "-c", STLJAX_WORKER, str(batch), str(n), str(repeats), method]
    env = {"JAX_PLATFORMS": "cpu", "JAX_ENABLE_X64": "1", "PATH": "/usr/bin:/bin"}
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800, env=env)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1:]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    """Run the selected parts, print them, write JSON to --out and the rerun command."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--parts", default="a,b,c")
    parser.add_argument("--quick", action="store_true", help="one policy, one seed, small batch")
    parser.add_argument(
        "--policies", nargs="*", help="run folders (default: every committed FRARL/PPO seed)"
    )
    parser.add_argument("--seeds", type=int, default=1, help="falsifier seeds per policy (a)")
    parser.add_argument("--first-seed", type=int, default=0, help="(a): seeds from this one")
    parser.add_argument(
        "--gradient-only", action="store_true", help="(a): only the gradient's first violation"
    )
    parser.add_argument("--gradient-budget", type=int, default=20)
    parser.add_argument(
        "--gradient-options", type=json.loads, default=CAR_FOLLOWING_OPTIONS, help="JSON"
    )
    parser.add_argument("--round-chains", type=int, default=8, help="(d): gradient chains")
    parser.add_argument("--ce-budget", type=int, default=1000, help="(a) to the first violation")
    parser.add_argument(
        "--depth-options", type=json.loads, default=DEPTH_OPTIONS, help="(a) equal time, JSON"
    )
    parser.add_argument(
        "--depth-seconds", type=float, default=6.0, help="(a): equal time T, per falsifier"
    )
    parser.add_argument(
        "--depth-budget", type=int, default=100_000, help="(a): simulations cap within T"
    )
    parser.add_argument(
        "--depth-repeats", type=int, default=3, help="(a): interleaved runs per equal-time pair"
    )
    parser.add_argument("--round-stride", type=int, default=1, help="(d): every k-th policy")
    parser.add_argument(
        "--tune-policies",
        nargs="*",
        default=["results/study/runs/ba_frarl/seed_0", "results/study/runs/acc_frarl/seed_0"],
        help="(e): FRARL runs to fine-tune",
    )
    parser.add_argument("--tune-steps", type=int, default=20480, help="(e): PPO steps per run")
    parser.add_argument(
        "--tables-from", type=Path, help="print (a)/(d)/(e) tables of a JSON; no run"
    )
    parser.add_argument("--cc-runs", type=int, default=10)
    parser.add_argument("--cc-first-seed", type=int, default=0, help="(b): seeds from this one")
    parser.add_argument("--cc-gradient-budget", type=int, default=100)
    parser.add_argument("--cc-ce-budget", type=int, default=1000)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.tables_from is not None:
        print(car_following_tables(json.loads(args.tables_from.read_text())))
        return
    if args.quick:
        args.policies, args.seeds, args.batch, args.repeats = _policies(args)[:1], 1, 128, 2
        args.depth_repeats = 1
        args.cc_runs = 2
    parts = set(args.parts.split(","))
    result = {
        "load_average_at_start": os.getloadavg(),
        "machine": platform.platform(),
        "python": platform.python_version(),
        "argv": sys.argv[1:],
    }
    if "a" in parts:
        result["a"] = part_a(args)
    if "b" in parts:
        result["b"] = part_b(args)
    if "c" in parts:
        result["c"] = part_c(args)
    if "d" in parts:
        result["d"] = part_d(args)
    if "e" in parts:
        result["e"] = part_e(args)
    from mtlfalsify.atomic import atomic_write_text

    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n", overwrite=True)
    print(
        json.dumps(
            {k: v.get("summary", v) for k, v in result.items() if isinstance(v, dict)}, indent=2
        )
    )
    print(car_following_tables(result))
    print("rerun:", shlex.join([".venv/bin/python", "benchmarks/differentiable.py", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
