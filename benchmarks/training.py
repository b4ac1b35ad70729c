"""Training throughput: FastPPO and SB3's PPO, on the native VecEnv and SB3's DummyVecEnv.

Measures environment steps per second of whole PPO iterations (rollout + update) with the
paper's hyper-parameters (``configs/ba_ppo.yaml``: 2048-step rollouts, 4 epochs of minibatch
128, shared 64x64 tanh network, one torch thread) on BA, for

- ``FastPPO``: what ``make_ppo`` builds (:class:`frarl.training.fast_ppo.FastPPO`, SB3's
  update with the gradients written out) on
  :class:`frarl.car_following.envs.vec_env.CarFollowingVecEnv` (one batched numpy simulator),
  with 16 envs x 128 steps and with 64 envs x 32 steps (the same 2048-step rollout);
- ``SB3 PPO`` with the same settings on the native VecEnv (16 x 128), on SB3's
  ``make_vec_env("frarl/BA-v0", n_envs=16)`` (a ``DummyVecEnv`` over 16 gymnasium envs with
  ``Monitor`` wrappers), and SB3 out of the box: one env and ``n_steps=2048`` (the baseline);

each as the median over ``--iterations`` timed iterations (after a warm-up one; the pipelines
take turns, one iteration each per round, so the machine's load falls on all alike) of CPU
time (``time.process_time``: what the process itself spent, the figure a loaded machine moves
least) and of wall time, the rollout-only rate (``collect_rollouts`` without the update), and
the speed-ups over the baseline. Then the wall time of one FRARL falsification
round (10 counterexamples, cross-entropy, budget 500 per run) against an untrained and a
briefly trained policy, and of one full-budget falsifier run. With ``--quality-steps N`` it
also trains FastPPO and SB3's PPO for N steps on the native VecEnv with ``--quality-seeds``
seeds each and prints both learning curves as mean +- standard deviation over the seeds
(deterministic reward and safe-distance violations on 1,000 test scenarios, and the
stochastic policy's mean training-episode return), to show the fast update learns as SB3's
does. Prints tables and writes ``--out`` (default ``benchmarks/results/training.json`` under
the current folder, never inside an installed package), then the command that reruns it.

Usage: ``python benchmarks/training.py [--iterations N] [--quality-steps N]
[--quality-seeds K] [--out FILE]``
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from results_file import write_results
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env

import frarl  # noqa: F401 -- registers frarl/BA-v0
from frarl.car_following.evaluation import evaluate
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.car_following.training.envs import closed_loop_system, search_space, spec_for
from frarl.car_following.training.envs import make_vec_env as make_native_env
from frarl.car_following.training.falsification import falsify_policy
from frarl.training.config import load_config
from frarl.training.ppo import make_ppo, ppo_kwargs, use_one_torch_thread
from mtlfalsify.falsify.run import falsify
from mtlfalsify.resources import shipped_config

BASELINE = "SB3 PPO, DummyVecEnv 1 env x 2048 steps (SB3 out of the box)"


class _Clock(BaseCallback):
    """CPU and wall time of each ``learn`` call: first rollout start to training end."""

    def __init__(self) -> None:
        super().__init__()
        self.starts: list[tuple[float, float]] = []
        self.spans: list[tuple[float, float]] = []

    def _on_rollout_start(self) -> None:
        if len(self.starts) == len(self.spans):
            self.starts.append((time.process_time(), time.perf_counter()))

    def _on_training_end(self) -> None:
        cpu, wall = self.starts[-1]
        self.spans.append((time.process_time() - cpu, time.perf_counter() - wall))

    def _on_step(self) -> bool:
        return True


def steps_per_second(models: dict[str, PPO], rounds: int) -> dict[str, dict[str, float]]:
    """Median steps/s of whole iterations (CPU and wall) and of rollouts alone, per pipeline.

    The pipelines take turns: each round runs one PPO iteration (rollout, GAE, update) of
    every pipeline, then one rollout of every pipeline, so a load that comes and goes on the
    machine falls on all of them alike. The first round (allocations, first reset) is a
    warm-up; the medians are over the ``rounds`` after it.
    """
    clocks = {name: _Clock() for name in models}
    collect: dict[str, list[float]] = {name: [] for name in models}
    for round_ in range(rounds + 1):
        for name, model in models.items():
            size = model.n_steps * model.env.num_envs
            model.learn(size, reset_num_timesteps=round_ == 0, callback=clocks[name])
        for name, model in models.items():
            callback = CallbackList([])
            callback.init_callback(model)
            tick = time.process_time()
            model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
            collect[name].append(time.process_time() - tick)
    rates = {}
    for name, model in models.items():
        size = model.n_steps * model.env.num_envs
        spans = clocks[name].spans[1:]
        rates[name] = {
            "ppo_cpu": size / statistics.median(cpu for cpu, _ in spans),
            "ppo_wall": size / statistics.median(wall for _, wall in spans),
            "rollout_cpu": size / statistics.median(collect[name][1:]),
        }
    return rates


def sb3_ppo(cfg, env, seed: int) -> PPO:
    """SB3's own PPO with exactly the settings ``make_ppo`` gives FastPPO."""
    use_one_torch_thread()
    return PPO("MlpPolicy", env, **ppo_kwargs(cfg, seed=seed))


class _Curve(BaseCallback):
    """Evaluates the deterministic policy on fixed scenarios every ``every`` steps."""

    def __init__(self, scenarios, every: int) -> None:
        super().__init__()
        self.scenarios, self.every, self.next, self.points = scenarios, every, 0, []

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.next:
            self.points.append(_point(self.model, self.scenarios))
            self.next += self.every

    def _on_step(self) -> bool:
        return True


def _point(model, scenarios) -> list[float]:
    """(steps, test reward, test violations, mean training-episode return) of ``model``."""
    m = evaluate(model, scenarios, system="ba", specs=False)
    episodes = [info["r"] for info in model.ep_info_buffer]
    ret = float(np.mean(episodes)) if episodes else 0.0
    return [model.num_timesteps, m.mean_reward, m.mean_safe_distance_violations, ret]


def learning_quality(cfg, train, steps: int, seeds: int) -> dict[str, list]:
    """Per-seed curves of FastPPO and SB3's PPO, same settings, same native VecEnv and seeds."""
    test = fixed_subset(scenario_set(cfg.env, "test"), 1000, 0)
    builders = {
        "FastPPO": lambda env, s: make_ppo(cfg.ppo, env, seed=s),
        "SB3 PPO": lambda env, s: sb3_ppo(cfg.ppo, env, s),
    }
    curves: dict[str, list] = {name: [] for name in builders}
    for seed in range(seeds):
        for name, build in builders.items():
            model = build(make_native_env(cfg, train, seed=seed), seed)
            curve = _Curve(test, steps // 5)
            model.learn(steps, callback=curve)
            curves[name].append([*curve.points, _point(model, test)])
    return curves


def _mean_sd(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{values.mean():.4f} +- {values.std(ddof=1) if len(values) > 1 else 0.0:.4f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--iterations", type=int, default=5, help="timed PPO iterations per pipeline"
    )
    parser.add_argument(
        "--quality-steps",
        type=int,
        default=0,
        help="also train N steps with FastPPO and SB3's PPO and compare curves (0: skip)",
    )
    parser.add_argument("--quality-seeds", type=int, default=3, help="seeds per algorithm")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("benchmarks/results/training.json"),
        help="JSON results (default: benchmarks/results/training.json in the current folder)",
    )
    args = parser.parse_args()
    command = (
        f"python benchmarks/training.py --iterations {args.iterations} "
        f"--quality-steps {args.quality_steps} --quality-seeds {args.quality_seeds} "
        f"--out {args.out}"
    )
    use_one_torch_thread()
    cfg = load_config(shipped_config("ba_ppo.yaml"))
    train = scenario_set(cfg.env, "train")
    wide = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, n_envs=64))
    wide_ppo = dataclasses.replace(cfg.ppo, n_steps=32)
    one_ppo = dataclasses.replace(cfg.ppo, n_steps=cfg.rollout_steps)
    # SB3's make_vec_env asks for render_mode="rgb_array"; no frames are needed here
    gym_kwargs = {"scenarios": train, "render_mode": None}
    pipelines = {
        "FastPPO, native VecEnv 16 envs x 128 steps (make_ppo, the default)": lambda: make_ppo(
            cfg.ppo, make_native_env(cfg, train, seed=0), seed=0
        ),
        "FastPPO, native VecEnv 64 envs x 32 steps": lambda: make_ppo(
            wide_ppo, make_native_env(wide, train, seed=0), seed=0
        ),
        "SB3 PPO, native VecEnv 16 envs x 128 steps": lambda: sb3_ppo(
            cfg.ppo, make_native_env(cfg, train, seed=0), 0
        ),
        "SB3 PPO, DummyVecEnv 16 envs x 128 steps": lambda: sb3_ppo(
            cfg.ppo,
            make_vec_env("frarl/BA-v0", n_envs=cfg.env.n_envs, seed=0, env_kwargs=gym_kwargs),
            0,
        ),
        BASELINE: lambda: sb3_ppo(
            one_ppo, make_vec_env("frarl/BA-v0", n_envs=1, seed=0, env_kwargs=gym_kwargs), 0
        ),
    }
    rows = steps_per_second({name: build() for name, build in pipelines.items()}, args.iterations)
    base = rows[BASELINE]
    for row in rows.values():
        row["speedup_cpu"] = row["ppo_cpu"] / base["ppo_cpu"]
        row["speedup_wall"] = row["ppo_wall"] / base["ppo_wall"]
    print(
        f"medians of {args.iterations} interleaved iterations; speed-up over the last row\n\n"
        "| pipeline | PPO steps/s, CPU time | PPO steps/s, wall | rollout-only steps/s, CPU "
        "| speed-up (CPU) | speed-up (wall) |"
    )
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        print(
            f"| {name} | {r['ppo_cpu']:,.0f} | {r['ppo_wall']:,.0f} | {r['rollout_cpu']:,.0f} "
            f"| {r['speedup_cpu']:.1f}x | {r['speedup_wall']:.1f}x |"
        )

    frarl_cfg = load_config(shipped_config("ba_frarl.yaml"))
    rounds = {}
    fresh = make_ppo(frarl_cfg.ppo, make_native_env(frarl_cfg, train, seed=0), seed=0)
    rounds["untrained policy"] = falsify_policy(fresh, frarl_cfg, n_scenarios=10, seed=0)[1]
    fresh.learn(40_960)
    rounds["after 40,960 PPO steps"] = falsify_policy(fresh, frarl_cfg, n_scenarios=10, seed=0)[1]
    # the cost of a policy the falsifier cannot break quickly: one run spending its budget
    system = closed_loop_system(fresh, "ba")
    tick = time.perf_counter()
    full = falsify(
        system,
        spec_for(frarl_cfg),
        search_space(frarl_cfg.falsification),
        budget=500,
        stop_on_falsification=False,
    )
    rounds["one full-budget run (no early stop)"] = {
        "runs": 1,
        "simulations": full.simulations,
        "found": "-",
        "verified": "-",
        "wall_time_s": time.perf_counter() - tick,
    }
    print("\n| FRARL falsification round | runs | simulations | found | verified | wall s |")
    print("|---|---|---|---|---|---|")
    for name, c in rounds.items():
        print(
            f"| {name} | {c['runs']} | {c['simulations']} | {c['found']} | {c['verified']} | "
            f"{c['wall_time_s']:.2f} |"
        )
    quality = (
        learning_quality(cfg, train, args.quality_steps, args.quality_seeds)
        if args.quality_steps
        else {}
    )
    if quality:
        print(
            f"\nmean +- sd over {args.quality_seeds} seeds (deterministic policy on 1,000 test "
            "scenarios; training return of the stochastic policy)\n"
        )
        print(
            "| steps | FastPPO reward | SB3 reward | FastPPO violations | SB3 violations "
            "| FastPPO train return | SB3 train return |"
        )
        print("|---|---|---|---|---|---|---|")
        fast, sb3 = quality["FastPPO"], quality["SB3 PPO"]
        for i in range(min(len(c) for c in fast + sb3)):
            cells = [
                _mean_sd([c[i][k] for c in curves]) for k in (1, 2, 3) for curves in (fast, sb3)
            ]
            print(f"| {fast[0][i][0]:,} | " + " | ".join(cells) + " |")
    payload = {
        "command": command,
        "machine": f"{platform.machine()} python {platform.python_version()}",
        "iterations": args.iterations,
        "timing": "medians per iteration; ppo_cpu: time.process_time, ppo_wall: perf_counter",
        "ppo_steps_per_s": rows,
        "falsification_round": rounds,
        "learning_quality": quality,
    }
    print()
    write_results(args.out, payload, command)


if __name__ == "__main__":
    main()
