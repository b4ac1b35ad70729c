"""PPO vs FRARL on the gusty pendulum (frarl/Pendulum-v0): the library's second worked example.

Trains each method for each seed through the public API only (SB3 PPO, ``frarl.ScenarioWrapper``,
``frarl.FrarlCallback``), then measures the deterministic policy on a held-out test set
(``held_out_scenarios``: naturalistic gusts, 30 % with a strong pulse) and under falsification
(cross-entropy, fresh seeds). Writes a JSON summary and prints a table.

    .venv/bin/python studies/pendulum.py --steps 60000 --seeds 0 1 2 --out results/pendulum.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import frarl
from frarl.car_following.evaluation.evaluate import deterministic_policy
from frarl.examples import pendulum
from frarl.gym_loop import GymClosedLoop
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.falsify.run import falsify
from mtlfalsify.spec import load


def train(method: str, seed: int, steps: int) -> tuple[PPO, float]:
    """One run: PPO on naturalistic gusts, or the same plus FRARL after a 1/4 warm-up."""
    venv = make_vec_env("frarl/Pendulum-v0", 4, seed=seed, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=128, seed=seed)
    callback = None
    if method == "frarl":
        callback = frarl.FrarlCallback(
            pendulum.SPEC_PATH, pendulum.search_space(), warmup_steps=steps // 4,
            every_iterations=5, n_scenarios=10, budget=200, max_runs=5, mixing_ratio=0.5,
            pool_size=50, seed=seed,
        )  # fmt: skip
    started = time.perf_counter()
    model.learn(steps, callback=callback)
    return model, time.perf_counter() - started


def measure(model: PPO, spec, n_test: int, n_falsify: int) -> dict[str, float]:
    """Violations on the test set, and what falsification finds (fresh seeds 100..)."""
    system = GymClosedLoop(pendulum.GustyPendulumEnv, deterministic_policy(model))
    space = pendulum.search_space()
    test = pendulum.held_out_scenarios(n_test, seed=12345)
    inputs = {"gust": test["gust"][:, : space.times.size]}
    rho = np.asarray(
        spec.robustness(system.simulate({"theta0": test["theta0"]}, inputs, space.times))
    )
    runs = [
        falsify(system, spec, space, method="cross-entropy", budget=300, seed=100 + k)
        for k in range(n_falsify)
    ]
    falsified = [r for r in runs if r.falsified]
    return {
        "test_violation_rate": float(np.mean(rho < 0)),
        "test_mean_robustness": float(np.mean(rho)),
        "falsified_runs": len(falsified) / len(runs),
        "falsification_min_robustness": float(min(r.robustness for r in runs)),
        "mean_simulations_to_falsification": (
            float(np.mean([r.simulations_to_falsification for r in falsified]))
            if falsified
            else None
        ),
    }


def main() -> None:
    """Run the study (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--test", type=int, default=500)
    parser.add_argument("--falsify-runs", type=int, default=10)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    spec = load(str(pendulum.SPEC_PATH))
    rows = []
    for seed in args.seeds:
        for method in ("ppo", "frarl"):
            model, wall = train(method, seed, args.steps)
            row = {"method": method, "seed": seed, "steps": args.steps, "train_wall_s": wall}
            row.update(measure(model, spec, args.test, args.falsify_runs))
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for method in ("ppo", "frarl"):
        mine = [r for r in rows if r["method"] == method]
        summary[method] = {
            key: float(np.mean([r[key] for r in mine]))
            for key in ("test_violation_rate", "test_mean_robustness", "falsified_runs",
                        "falsification_min_robustness", "train_wall_s")
        }  # fmt: skip
    print(f"{'method':8} {'test viol.':>10} {'falsified':>10} {'min rho':>8}")
    for method, s in summary.items():
        print(
            f"{method:8} {s['test_violation_rate']:10.3f} {s['falsified_runs']:10.2f} "
            f"{s['falsification_min_robustness']:8.3f}"
        )
    command = "studies/pendulum.py --steps {} --seeds {}".format(
        args.steps, " ".join(map(str, args.seeds))
    )
    print(f"rerun: .venv/bin/python {command}")
    if args.out:
        text = json.dumps({"command": command, "runs": rows, "mean": summary}, indent=2)
        atomic_write_text(args.out, text + "\n", overwrite=True)


if __name__ == "__main__":
    main()
