"""Environment benchmark: how fast the car-following world steps, and a full evaluation.

Measures (each the best of ``--repeats`` runs, CPU only):

- steps/s of the single gymnasium env (``gymnasium.make("frarl/BA-v0")``, with its wrappers),
  zero actions, resets included;
- env-steps/s of the native SB3 VecEnv at 16 and 256 envs;
- env-steps/s of the bare batched simulator (``CarFollowingBatch``) at B = 28,037;
- the time to roll out a 64x64 tanh MLP policy (torch, 1 thread, the paper's network shape
  with random weights) over all 28,037 scenarios of the synthetic naturalistic test split
  (``frarl.car_following.envs.rollout.rollout``: rewards, outcomes, safe-distance violations);
  target under 10 s. A random-weight MLP crashes early, so the evaluation is also timed with the MLP
  evaluated at every step but the action taken from a gap-keeping controller, whose episodes
  last until the lane end: the cost of evaluating a policy that has learnt to drive. The
  dataset generation (first run only, then cached) is timed separately.

Usage::

    .venv/bin/python benchmarks/env.py [--quick] [--repeats N] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


CPU_SECONDS: dict[int, float] = {}  # id(fn) -> best process CPU time of the last best_of


def best_of(repeats: int, fn) -> float:
    """Best wall time of ``repeats`` runs; the best CPU time goes to ``CPU_SECONDS``.

    On a loaded machine wall time includes waiting for a core; process CPU time does not,
    so both are reported.
    """
    walls, cpus = [], []
    for _ in range(repeats):
        cpu, start = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu)
    CPU_SECONDS[id(fn)] = min(cpus)
    return min(walls)


def single_env_rate(steps: int, repeats: int, scenarios) -> float:
    import gymnasium as gym

    import frarl  # noqa: F401  (registers the ids)

    env = gym.make("frarl/BA-v0", scenarios=scenarios)
    action = np.zeros(1, dtype=np.float32)

    def run() -> None:
        env.reset(seed=0)
        for _ in range(steps):
            *_, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()

    return steps / best_of(repeats, run)


def vec_env_rate(n_envs: int, iterations: int, repeats: int, scenarios) -> float:
    from frarl.car_following.envs.vec_env import CarFollowingVecEnv

    venv = CarFollowingVecEnv(n_envs, "ba", scenarios, seed=0)
    actions = np.zeros((n_envs, 1), dtype=np.float32)

    def run() -> None:
        venv.reset()
        for _ in range(iterations):
            venv.step(actions)

    return n_envs * iterations / best_of(repeats, run)


def batch_rate(scenarios, steps: int, repeats: int) -> float:
    from frarl.car_following.envs.dynamics import CarFollowingBatch

    n = len(scenarios)
    sim = CarFollowingBatch(n)
    accel = np.asarray(scenarios.lead_accel, dtype=np.float64)
    zeros = np.zeros(n)

    def run() -> None:
        sim.reset(scenarios.gap0, scenarios.v_lead0, scenarios.v_ego0, accel,
                  rng=np.random.default_rng(0))  # fmt: skip
        for _ in range(steps):
            sim.step(zeros)
            sim.observe()

    return n * steps / best_of(repeats, run)


def mlp_policy():
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = torch.nn.Sequential(
        torch.nn.Linear(5, 64), torch.nn.Tanh(), torch.nn.Linear(64, 64), torch.nn.Tanh(),
        torch.nn.Linear(64, 1), torch.nn.Tanh(),
    )  # fmt: skip

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(obs)).numpy()

    return policy, net


def seconds(results: dict[str, float], key: str) -> str:
    return f"{results[key + '_s']:.2f} s (cpu {results[key + '_cpu_s']:.2f} s)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, 2,000 scenarios")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "env.json")
    args = parser.parse_args(argv)

    from frarl.car_following.envs.rollout import rollout
    from frarl.car_following.scenarios import random_scenarios
    from frarl.car_following.scenarios.synthetic import naturalistic_split

    small = random_scenarios(200, seed=0)
    start = time.perf_counter()
    test = naturalistic_split("test")
    test_load_s = time.perf_counter() - start
    if args.quick:
        test = test[:2000]
    single_steps = 2_000 if args.quick else 20_000
    results: dict[str, float] = {
        "single_env_steps_per_s": single_env_rate(single_steps, args.repeats, small),
        "vec_env_16_steps_per_s": vec_env_rate(
            16, 200 if args.quick else 2000, args.repeats, small
        ),
        "vec_env_256_steps_per_s": vec_env_rate(
            256, 100 if args.quick else 500, args.repeats, small
        ),
        "batched_sim_steps_per_s": batch_rate(test, 100 if args.quick else 500, args.repeats),
    }
    policy, net = mlp_policy()
    import torch

    obs = np.random.default_rng(0).standard_normal((len(test), 5)).astype(np.float32)
    results["mlp_forward_ms"] = 1e3 * best_of(args.repeats, lambda: policy(obs))
    last = {}

    def evaluate() -> None:
        last["result"] = rollout("ba", policy, test, seed=0)

    results["full_evaluation_s"] = best_of(args.repeats, evaluate)
    results["full_evaluation_cpu_s"] = CPU_SECONDS[id(evaluate)]
    results["mean_episode_steps"] = float(last["result"].steps.mean())

    def driver(o: np.ndarray) -> np.ndarray:
        gap, dv, v = o[:, 0] * 50.0, o[:, 1] * 10.0, o[:, 2] * 30.0
        return np.clip((0.3 * (gap - 2.0 - v) - dv) / 10.0, -1.0, 1.0)[:, None]

    def driving(o: np.ndarray) -> np.ndarray:
        # the MLP's cost is paid, its output ignored: the gap-keeping driver acts instead
        policy(o)
        return driver(o)

    def evaluate_driving() -> None:
        last["result"] = rollout("ba", driving, test, seed=0)

    results["full_evaluation_driving_s"] = best_of(args.repeats, evaluate_driving)
    results["full_evaluation_driving_cpu_s"] = CPU_SECONDS[id(evaluate_driving)]

    def evaluate_driver_only() -> None:
        rollout("ba", driver, test, seed=0)

    results["full_evaluation_driver_only_s"] = best_of(args.repeats, evaluate_driver_only)
    results["full_evaluation_driver_only_cpu_s"] = CPU_SECONDS[id(evaluate_driver_only)]
    results["driving_mean_episode_steps"] = float(last["result"].steps.mean())
    results["driving_collision_rate"] = last["result"].collision_rate
    results["test_scenarios"] = len(test)
    results["test_split_load_s"] = test_load_s

    command = "python benchmarks/env.py" + (" --quick" if args.quick else "")
    rows = [
        ("single env (gym.make, wrappers)", f"{results['single_env_steps_per_s']:,.0f} steps/s"),
        ("VecEnv, 16 envs", f"{results['vec_env_16_steps_per_s']:,.0f} steps/s"),
        ("VecEnv, 256 envs", f"{results['vec_env_256_steps_per_s']:,.0f} steps/s"),
        (
            f"batched simulator, B = {len(test):,}",
            f"{results['batched_sim_steps_per_s']:,.0f} steps/s",
        ),
        (f"64x64 MLP forward, {len(test):,} obs", f"{results['mlp_forward_ms']:.1f} ms"),
        (f"full evaluation, {len(test):,} scenarios", seconds(results, "full_evaluation")),
        ("  (mean episode length)", f"{results['mean_episode_steps']:.0f} steps"),
        ("  same, MLP + gap-keeping driver", seconds(results, "full_evaluation_driving")),
        ("  (mean episode length)", f"{results['driving_mean_episode_steps']:.0f} steps"),
        ("  same, driver only (no MLP)", seconds(results, "full_evaluation_driver_only")),
        ("test split load/generate", f"{results['test_split_load_s']:.2f} s"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"$ {command}")
    for name, value in rows:
        print(f"{name:<{width}}  {value:>26}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "schema_version": 1,
        "command": command,
        "machine": {
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
        },
        "policy": str(net),
        "results": results,
    }
    args.out.write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
