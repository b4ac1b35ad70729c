"""Differentiable robustness benchmark: the gradient falsifier and the torch monitor.

(a) On committed FRARL/PPO policies (``results/study/runs/<run>/seed_<k>/model.zip``, loaded by
    :func:`frarl.training.post.load_run_policy`), per policy and seed: simulations to the first
    violation of the safety spec for ``gradient`` (1 chain; a forward + backward pass and its
    numpy re-check count as one simulation) and ``cross-entropy`` (the runs' config); then, at
    equal wall time, the best robustness each reaches without stopping (gradient with
    ``--chains`` parallel chains for ``--depth-budget`` rounds, cross-entropy's best within the
    same seconds, read off its per-round history).
(b) Chasing cars CC1/CC2/CC5 (instance 1: pchip inputs) against zlscheck's mean simulations
    (8.8, 4.7, 2.0): ``gradient`` on :class:`~mtlfalsify.systems.chasing_cars_adjoint.
    DifferentiableChasingCars` with Adam (lr 0.1; exact, and log-sum-exp gradients with tau 0.3
    and patience 4) and with the projection-arc line search (``line_search`` 4, ``patience`` 1;
    every arc point counts), and ``cross-entropy``, in the
    same run, ``--cc-runs`` seeds each; a run that does not falsify within its budget counts as
    its budget in the mean. The options are the same for the three specs.
(c) The FRARL safety spec ``G (!(gap <= 0) & !(v_ego < 0))`` on a (1024, 500) batch, forward +
    backward on CPU: ours (exact and logsumexp, float32 and float64) against stljax 1.1.3 in
    its own interpreter (``.peers/stljax/bin/python``), median of ``--repeats``.

The machine is shared with other work while these run: quote medians, compare within a run.

Usage::

    .venv/bin/python benchmarks/differentiable.py [--quick] [--out PATH] [--parts a,c]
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
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "differentiable.json"
STLJAX_PYTHON = ROOT / ".peers" / "stljax" / "bin" / "python"
ZLSCHECK = {"CC1": 8.8, "CC2": 4.7, "CC5": 2.0}
SAFETY = "G (!(gap <= 0) & !(v_ego < 0))"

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


def part_a(args: argparse.Namespace) -> dict:
    """Simulations to falsification and depth at equal wall time on committed policies."""
    from frarl.training.envs import closed_loop_system, search_space, spec_for
    from frarl.training.post import load_run_policy
    from mtlfalsify.falsify import falsify

    rows = []
    for folder in args.policies:
        cfg, model = load_run_policy(ROOT / folder)
        system = closed_loop_system(model, cfg.system)
        space, spec = search_space(cfg.falsification), spec_for(cfg)
        for seed in range(args.seeds):
            row = {"policy": folder, "seed": seed}
            for method, options, budget in (
                ("gradient", {}, args.gradient_budget),
                ("cross-entropy", {}, cfg.falsification.budget),
            ):
                r = falsify(
                    system, spec, space, method=method, budget=budget, seed=seed, options=options
                )
                row[method] = {
                    "falsified": r.falsified,
                    "simulations_to_falsification": r.simulations_to_falsification,
                    "robustness": r.robustness,
                    "wall_s": r.wall_time,
                }
            deep = falsify(
                system,
                spec,
                space,
                method="gradient",
                seed=seed,
                budget=args.chains * args.depth_budget,
                options={"chains": args.chains},
                stop_on_falsification=False,
            )
            ce = falsify(
                system,
                spec,
                space,
                method="cross-entropy",
                seed=seed,
                budget=args.ce_depth_budget,
                stop_on_falsification=False,
            )
            within = [h.best_robustness for h in ce.history if h.elapsed <= deep.wall_time]
            row["equal_time"] = {
                "wall_s": deep.wall_time,
                "gradient_robustness": deep.robustness,
                "gradient_simulations": deep.simulations,
                "cross_entropy_robustness": min(within) if within else None,
                "cross_entropy_simulations": max(
                    (h.simulations for h in ce.history if h.elapsed <= deep.wall_time), default=0
                ),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    return {"rows": rows, "summary": _summary_a(rows)}


def _summary_a(rows: list[dict]) -> dict:
    def sims(method: str) -> list[int]:
        return [r[method]["simulations_to_falsification"] for r in rows if r[method]["falsified"]]

    deeper = [
        r["equal_time"]["gradient_robustness"] <= r["equal_time"]["cross_entropy_robustness"]
        for r in rows
        if r["equal_time"]["cross_entropy_robustness"] is not None
    ]
    return {
        "runs": len(rows),
        "gradient_falsified": len(sims("gradient")),
        "cross_entropy_falsified": len(sims("cross-entropy")),
        "gradient_median_simulations": statistics.median(sims("gradient"))
        if sims("gradient")
        else None,
        "cross_entropy_median_simulations": (
            statistics.median(sims("cross-entropy")) if sims("cross-entropy") else None
        ),
        "gradient_at_least_as_deep": f"{sum(deeper)}/{len(deeper)}",
    }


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
                {"line_search": 4, "patience": 1},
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
                for seed in range(args.cc_runs)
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
        "--policies",
        nargs="*",
        default=[
            "results/study/runs/ba_frarl/seed_0",
            "results/study/runs/acc_frarl/seed_0",
            "results/study/runs/ba_ppo/seed_0",
            "results/study/runs/acc_ppo/seed_0",
        ],
    )
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--gradient-budget", type=int, default=40)
    parser.add_argument("--chains", type=int, default=8)
    parser.add_argument("--depth-budget", type=int, default=6, help="gradient rounds (a)")
    parser.add_argument("--ce-depth-budget", type=int, default=2000)
    parser.add_argument("--cc-runs", type=int, default=10)
    parser.add_argument("--cc-gradient-budget", type=int, default=100)
    parser.add_argument("--cc-ce-budget", type=int, default=1000)
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.quick:
        args.policies, args.seeds, args.batch, args.repeats = args.policies[:1], 1, 128, 2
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
    from mtlfalsify.atomic import atomic_write_text

    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n", overwrite=True)
    print(
        json.dumps(
            {k: v.get("summary", v) for k, v in result.items() if isinstance(v, dict)}, indent=2
        )
    )
    print("rerun:", shlex.join([".venv/bin/python", "benchmarks/differentiable.py", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
