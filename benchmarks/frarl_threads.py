"""FRARL through the library: what torch's thread count costs the falsifier (issue 25.2).

A library user's ``PPO.learn(..., callback=frarl.FrarlCallback(...))`` runs in a process with
torch's default thread count (one per core), where ``frarl train`` pins one thread
(``frarl.training.ppo.use_one_torch_thread``). The closed loop calls the policy once per
step on at most a population of observations, a forward pass too small to share among
threads. Each setting trains the same PPO + FRARL run on the gusty pendulum in a fresh
process:

- ``before``: the library as it was: the closed loop on torch's default threads;
- ``library``: the library now: the closed loop on one thread (``frarl.gym_loop.torch_threads``
  around each round), training on the user's count;
- ``frarl train``: ``torch.set_num_threads(1)`` for the whole process.

It prints a table (learn wall time, of which falsification rounds, and a 50-observation
forward pass of the policy) and writes JSON to ``--out``.

Usage::

    .venv/bin/python benchmarks/frarl_threads.py [--steps 1024] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "frarl_threads.json"
SETTINGS = ("before", "library", "frarl train")


def child(setting: str, steps: int) -> dict[str, object]:
    """One FRARL run under ``setting`` (module docstring), timed."""
    sys.path.insert(0, str(ROOT))
    import numpy as np
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import frarl
    from frarl import gym_loop
    from frarl.examples import pendulum
    from frarl.policy import deterministic_policy
    from mtlfalsify import parse

    default = torch.get_num_threads()
    if setting == "before":  # the closed loop left on the process's count
        gym_loop.POLICY_THREADS = default
    elif setting == "frarl train":
        from frarl.training.ppo import use_one_torch_thread

        use_one_torch_thread()
    venv = make_vec_env("frarl/Pendulum-v0", 2, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=4, seed=0)
    # a bound |theta| never passes (the episode ends at 1 rad): like a robust policy's, every
    # round spends its whole budget (max_runs x budget simulations) in the closed loop
    callback = frarl.FrarlCallback(
        parse("G (abs(theta) < 2)"),
        pendulum.search_space(),
        every_iterations=1,
        n_scenarios=5,
        budget=100,
        max_runs=2,
    )
    started = time.perf_counter()
    model.learn(steps, callback=callback)
    learn_s = time.perf_counter() - started
    policy = deterministic_policy(model)
    obs = np.random.default_rng(0).random((50, 3)).astype(np.float32)
    with gym_loop.torch_threads():
        for _ in range(20):
            policy(obs)
        started = time.perf_counter()
        for _ in range(200):
            policy(obs)
        forward_ms = (time.perf_counter() - started) / 200 * 1e3
    return {
        "setting": setting,
        "torch_default_threads": default,
        "training_threads": torch.get_num_threads(),
        "closed_loop_threads": gym_loop.POLICY_THREADS,
        "steps": steps,
        "learn_s": learn_s,
        "falsification_s": float(sum(row["wall_time_s"] for row in callback.history)),
        "rounds": callback.rounds,
        "simulations": int(sum(row["simulations"] for row in callback.history)),
        "forward_50_obs_ms": forward_ms,
    }


def main(argv: list[str] | None = None) -> int:
    """Run every setting in its own process, print the table, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1024, help="PPO steps per run")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON file to write")
    parser.add_argument("--child", choices=SETTINGS, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.steps)))
        return 0
    python = Path(sys.executable)
    if python.is_relative_to(ROOT):
        python = python.relative_to(ROOT)
    command = f"{python} benchmarks/frarl_threads.py --steps {args.steps}"
    if args.out != DEFAULT_OUT:
        command += f" --out {shlex.quote(str(args.out))}"
    rows = []
    for setting in SETTINGS:
        run = subprocess.run(
            [sys.executable, __file__, "--child", setting, "--steps", str(args.steps)],
            check=True,
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        rows.append(json.loads(run.stdout.strip().splitlines()[-1]))
    print(f"$ {command}")
    header = ("setting", "threads train/loop", "learn s", "of which FRARL s", "forward 50 obs")
    print(f"{header[0]:<12} {header[1]:>18} {header[2]:>8} {header[3]:>17} {header[4]:>15}")
    for r in rows:
        threads = f"{r['training_threads']}/{r['closed_loop_threads']}"
        print(
            f"{r['setting']:<12} {threads:>18} {r['learn_s']:>8.1f} "
            f"{r['falsification_s']:>17.1f} {r['forward_50_obs_ms']:>12.3f} ms"
        )
    print(f"({rows[0]['rounds']} rounds, {rows[0]['simulations']} simulations per run)")
    payload = {
        "schema_version": 1,
        "command": command,
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "load_average": list(os.getloadavg()),
        },
        "results": rows,
    }
    from results_file import write_results

    write_results(args.out, payload, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
