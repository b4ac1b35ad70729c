"""Training throughput: PPO on the native VecEnv vs SB3's default DummyVecEnv pipeline.

Measures environment steps per second of whole PPO iterations (rollout + update) with the
paper's hyper-parameters (``configs/ba_ppo.yaml``: 16 envs x 128 steps, 4 epochs, minibatch
128, shared 64x64 tanh network, one torch thread) on BA, for

- ``native``: :class:`frarl.car_following.envs.vec_env.CarFollowingVecEnv` (one batched numpy
  simulator), with 16 envs x 128 steps and with 64 envs x 32 steps (the same 2048-step rollout);
- ``dummy``: SB3's ``make_vec_env("frarl/BA-v0", n_envs=16)`` -- a ``DummyVecEnv`` over 16
  gymnasium envs with ``Monitor`` wrappers -- the same env, the same PPO settings;
- ``dummy-1``: SB3's out-of-the-box setup, one env and ``n_steps=2048`` (same rollout size);

the rollout-only rate of each (``collect_rollouts`` without the update), and the wall time of
one FRARL falsification round (10 counterexamples, cross-entropy, budget 500 per run) against
an untrained and a briefly trained policy, and the cost of one full-budget falsifier run.
With ``--quality-steps N`` it also trains PPO for N steps on the native VecEnv and on the
16-env DummyVecEnv and prints both learning curves (deterministic reward and safe-distance
violations on 1,000 test scenarios), to show the faster pipeline learns as well. Prints tables
and writes ``--out`` (default ``benchmarks/results/training.json`` under the current folder,
never inside an installed package), then the command that reruns it.

Usage: ``python benchmarks/training.py [--iterations N] [--quality-steps N] [--out FILE]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.env_util import make_vec_env

import frarl  # noqa: F401 -- registers frarl/BA-v0
from frarl.car_following.evaluation import evaluate
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.car_following.training.envs import closed_loop_system, search_space, spec_for
from frarl.car_following.training.envs import make_vec_env as make_native_env
from frarl.car_following.training.falsification import falsify_policy
from frarl.training.config import load_config
from frarl.training.ppo import make_ppo, use_one_torch_thread
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.falsify.run import falsify
from mtlfalsify.resources import shipped_config


def steps_per_second(model, iterations: int) -> tuple[float, float]:
    """(whole-iteration rate, rollout-only rate) in env steps/s, after one warm-up iteration."""
    rollout = model.n_steps * model.env.num_envs
    model.learn(rollout, reset_num_timesteps=True)  # warm-up: allocations, first reset
    tick = time.perf_counter()
    model.learn(rollout * iterations, reset_num_timesteps=False)
    whole = rollout * iterations / (time.perf_counter() - tick)
    callback = CallbackList([])
    callback.init_callback(model)
    tick = time.perf_counter()
    for _ in range(iterations):
        model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    collect = rollout * iterations / (time.perf_counter() - tick)
    return whole, collect


class _Curve(BaseCallback):
    """Evaluates the deterministic policy on fixed scenarios every ``every`` steps."""

    def __init__(self, scenarios, every: int) -> None:
        super().__init__()
        self.scenarios, self.every, self.next, self.points = scenarios, every, 0, []

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.next:
            m = evaluate(self.model, self.scenarios, system="ba", specs=False)
            self.points.append((self.num_timesteps, m.mean_reward, m.mean_safe_distance_violations))
            self.next += self.every

    def _on_step(self) -> bool:
        return True


def learning_quality(cfg, train, steps: int) -> dict[str, list]:
    """Same-budget reward/violation curves of PPO on the native VecEnv and on DummyVecEnv."""
    test = fixed_subset(scenario_set(cfg.env, "test"), 1000, 0)
    envs = {
        "native": make_native_env(cfg, train, seed=0),
        "dummy": make_vec_env(
            "frarl/BA-v0",
            n_envs=cfg.env.n_envs,
            seed=0,
            env_kwargs={"scenarios": train, "render_mode": None},
        ),
    }
    curves = {}
    for name, env in envs.items():
        model = make_ppo(cfg.ppo, env, seed=0)
        curve = _Curve(test, steps // 5)
        model.learn(steps, callback=curve)
        m = evaluate(model, test, system="ba", specs=False)
        curves[name] = [
            *curve.points,
            (model.num_timesteps, m.mean_reward, m.mean_safe_distance_violations),
        ]
    return curves


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, default=5, help="timed PPO iterations")
    parser.add_argument(
        "--quality-steps",
        type=int,
        default=0,
        help="also train N steps on each pipeline and compare learning curves (0: skip)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("benchmarks/results/training.json"),
        help="JSON results (default: benchmarks/results/training.json in the current folder)",
    )
    args = parser.parse_args()
    command = (
        f"python benchmarks/training.py --iterations {args.iterations} "
        f"--quality-steps {args.quality_steps} --out {args.out}"
    )
    use_one_torch_thread()
    cfg = load_config(shipped_config("ba_ppo.yaml"))
    train = scenario_set(cfg.env, "train")
    rows = {}
    native = make_ppo(cfg.ppo, make_native_env(cfg, train, seed=0), seed=0)
    rows["native (16 envs x 128 steps)"] = steps_per_second(native, args.iterations)
    wide = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, n_envs=64))
    wide_ppo = dataclasses.replace(cfg.ppo, n_steps=32)
    rows["native (64 envs x 32 steps)"] = steps_per_second(
        make_ppo(wide_ppo, make_native_env(wide, train, seed=0), seed=0), args.iterations
    )
    # SB3's make_vec_env asks for render_mode="rgb_array"; no frames are needed here
    dummy_env = make_vec_env(
        "frarl/BA-v0",
        n_envs=cfg.env.n_envs,
        seed=0,
        env_kwargs={"scenarios": train, "render_mode": None},
    )
    rows["DummyVecEnv (16 envs)"] = steps_per_second(
        make_ppo(cfg.ppo, dummy_env, seed=0), args.iterations
    )
    one_ppo = dataclasses.replace(cfg.ppo, n_steps=cfg.rollout_steps)
    dummy_1 = make_vec_env(
        "frarl/BA-v0", n_envs=1, seed=0, env_kwargs={"scenarios": train, "render_mode": None}
    )
    rows["DummyVecEnv (1 env, n_steps 2048)"] = steps_per_second(
        make_ppo(one_ppo, dummy_1, seed=0), args.iterations
    )
    base = rows["DummyVecEnv (1 env, n_steps 2048)"][0]  # SB3's out-of-the-box pipeline
    print("| pipeline | PPO steps/s (rollout + update) | rollout-only steps/s | speed-up |")
    print("|---|---|---|---|")
    for name, (whole, collect) in rows.items():
        print(f"| {name} | {whole:,.0f} | {collect:,.0f} | {whole / base:.1f}x |")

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
    quality = learning_quality(cfg, train, args.quality_steps) if args.quality_steps else {}
    if quality:
        print("\n| steps | native reward | native violations | dummy reward | dummy violations |")
        print("|---|---|---|---|---|")
        for a, b in zip(quality["native"], quality["dummy"], strict=False):
            print(f"| {a[0]:,} | {a[1]:.4f} | {a[2]:.2f} | {b[1]:.4f} | {b[2]:.2f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        args.out,
        json.dumps(
            {
                "command": command,
                "machine": f"{platform.machine()} python {platform.python_version()}",
                "iterations": args.iterations,
                "ppo_steps_per_s": {k: {"ppo": v[0], "rollout": v[1]} for k, v in rows.items()},
                "falsification_round": rounds,
                "learning_quality": quality,
            },
            indent=2,
        ),
        overwrite=True,
    )
    print(f"\nwrote {args.out}")
    print(f"rerun: {command}")


if __name__ == "__main__":
    main()
