"""What a portfolio adversary costs per training step, against cross-entropy alone (issue 26.1).

The same tiny PPO + FRARL run on the gusty pendulum (``frarl/examples/pendulum.py``: 2 envs,
64-step rollouts, a falsification round every iteration past a 256-step warm-up, rounds of
at most ``--max-runs`` runs of ``--budget`` simulations) with each adversary:

- ``cross-entropy``: one falsifier (what ``FrarlCallback`` did before the portfolio);
- ``round-robin``, ``bandit``: cross-entropy, CMA-ES and uniform sampling, one per round;
- ``all``: the three every round, each with its whole budget.

Each adversary runs against two specs: ``upright`` (the example's ``G (abs(theta) < 0.5)``,
which the barely trained policy violates, so a round stops at its first falsifying
populations) and ``clean`` (``G (abs(theta) < 100)``, which nothing violates, so every round
spends its whole budget: the worst case, and what a round of a hardened policy costs).
For each it reports the learn wall time per training step, the falsification rounds' part of
it (the ``wall_time_s`` of the log rows), the simulations and the rounds that found a
verified counterexample. torch runs on one thread, as ``frarl train`` does.

Usage::

    .venv/bin/python benchmarks/frarl_portfolio.py [--steps 2560] [--budget 100] [--max-runs 2]
        [--out benchmarks/results/frarl_portfolio.json]
"""

from __future__ import annotations

import argparse
import platform
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "frarl_portfolio.json"
PORTFOLIO = ["cross-entropy", "cma", "uniform"]
SETTINGS = {
    "cross-entropy": ("cross-entropy", "round-robin"),
    "round-robin": (PORTFOLIO, "round-robin"),
    "bandit": (PORTFOLIO, "bandit"),
    "all": (PORTFOLIO, "all"),
}


SPECS = {"upright": None, "clean": "G (abs(theta) < 100)"}


def run(setting: str, spec: str, steps: int, budget: int, max_runs: int) -> dict[str, object]:
    """One FRARL run with the adversary of ``setting`` (module docstring), timed."""
    sys.path.insert(0, str(ROOT))
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import frarl
    from frarl.examples import pendulum
    from mtlfalsify import parse

    torch.set_num_threads(1)
    method, schedule = SETTINGS[setting]
    venv = make_vec_env("frarl/Pendulum-v0", 2, seed=0, wrapper_class=frarl.ScenarioWrapper)
    model = PPO(
        "MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0,
        policy_kwargs={"net_arch": [32, 32]},
    )  # fmt: skip
    callback = frarl.FrarlCallback(
        pendulum.SPEC_PATH if SPECS[spec] is None else parse(SPECS[spec]),
        pendulum.search_space(), method=method, schedule=schedule,
        every_iterations=1, warmup_steps=256, n_scenarios=5, budget=budget, max_runs=max_runs,
        mixing_ratio=0.5, pool_size=20, seed=0,
    )  # fmt: skip
    started = time.perf_counter()
    model.learn(steps, callback=callback)
    learn_s = time.perf_counter() - started
    rows = callback.history
    falsify_s = sum(float(r["wall_time_s"]) for r in rows)
    found = {}
    for row in rows:
        found[row["round"]] = found.get(row["round"], 0) + int(row["verified"])
    by_method: dict[str, int] = {}
    for row in rows:
        by_method[row["method"]] = by_method.get(row["method"], 0) + 1
    return {
        "setting": setting,
        "spec": spec,
        "methods": method if isinstance(method, list) else [method],
        "schedule": schedule,
        "steps": model.num_timesteps,
        "rounds": callback.rounds,
        "falsifier_runs_by_method": by_method,
        "rounds_with_counterexamples": sum(1 for v in found.values() if v),
        "simulations": sum(int(r["simulations"]) for r in rows),
        "learn_s": learn_s,
        "falsification_s": falsify_s,
        "learn_ms_per_step": 1000 * learn_s / model.num_timesteps,
        "falsification_ms_per_step": 1000 * falsify_s / model.num_timesteps,
    }


def main(argv: list[str] | None = None) -> int:
    """Run every setting, print the table and the rerun command, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2560)
    parser.add_argument("--budget", type=int, default=100)
    parser.add_argument("--max-runs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    results = [
        run(setting, spec, args.steps, args.budget, args.max_runs)
        for spec in SPECS
        for setting in SETTINGS
    ]
    print(
        "| spec | adversary | rounds | runs by falsifier | rounds finding | simulations "
        "| learn ms/step | falsification ms/step | vs cross-entropy |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        base = next(b for b in results if b["spec"] == r["spec"])["falsification_ms_per_step"]
        runs = ", ".join(f"{k} {v}" for k, v in r["falsifier_runs_by_method"].items())
        ratio = r["falsification_ms_per_step"] / base if base else float("nan")
        print(
            f"| {r['spec']} | {r['setting']} | {r['rounds']} | {runs} | "
            f"{r['rounds_with_counterexamples']} | "
            f"{r['simulations']} | {r['learn_ms_per_step']:.2f} | "
            f"{r['falsification_ms_per_step']:.2f} | {ratio:.2f}x |"
        )
    shown = args.out.resolve()
    shown = shown.relative_to(ROOT) if shown.is_relative_to(ROOT) else shown
    command = " ".join(
        [".venv/bin/python", "benchmarks/frarl_portfolio.py", "--steps", str(args.steps),
         "--budget", str(args.budget), "--max-runs", str(args.max_runs),
         "--out", shlex.quote(str(shown))]
    )  # fmt: skip
    payload = {
        "schema_version": 1,
        "command": command,
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "results": results,
    }
    from results_file import write_results

    write_results(args.out, payload, command)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
