"""The main job (``make demo``): PPO vs FRARL on the braking assistant, end to end.

On the built-in synthetic naturalistic data (generated and cached on first use), it

1. trains a short PPO run and a short FRARL run on BA (``configs/demo_ba_ppo.yaml`` and
   ``configs/demo_ba_frarl.yaml``: 200,000 steps each, FRARL with a 40,000-step warm-up and a
   cross-entropy falsification round every 10 PPO iterations);
2. falsifies both final policies (5 cross-entropy runs of at most 500 simulations each,
   against ``G(!collision & !reverse)``);
3. evaluates both on the full test split (28,037 scenarios) and on 28,037 random scenarios;
4. prints the comparison table (shaped like the paper's Tables II and III) and writes the
   Markdown report with learning-curve PNGs.

Everything lands under ``runs/demo/`` (git-ignored; the demo replaces its own previous runs).
Longer runs use the same commands with the full configs, e.g.
``frarl train configs/ba_frarl.yaml --out runs/ba_frarl``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from frarl.car_following.report import rate_table
from frarl.reporting import find_runs, write_report
from frarl.training.config import load_config, override
from frarl.training.post import evaluate_run, falsify_run
from frarl.training.trainer import train
from mtlfalsify.errors import MtlError
from mtlfalsify.resources import shipped_config

CONFIGS = {"ppo": "demo_ba_ppo.yaml", "frarl": "demo_ba_frarl.yaml"}


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; ``--steps N`` shortens or lengthens both training runs."""
    parser = argparse.ArgumentParser(
        prog="python -m frarl.car_following.demo", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", default="runs/demo", help="demo folder (default runs/demo)")
    parser.add_argument("--steps", type=int, help="training steps per run (default 200000)")
    parser.add_argument("--falsify-runs", type=int, default=5)
    parser.add_argument("--falsify-budget", type=int, default=500)
    args = parser.parse_args(argv)
    try:  # both configs are checked before the first run trains
        configs = {
            method: override(
                load_config(shipped_config(name)),
                where="command line",
                labels={"total_steps": "--steps"},
                total_steps=args.steps,
            )
            for method, name in CONFIGS.items()
        }
    except MtlError as exc:  # a bad --steps: one located line, exit 2
        print(f"frarl demo: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    started = time.perf_counter()
    rows = []
    for method, cfg in configs.items():
        run = out / f"ba_{method}"
        tick = time.perf_counter()
        _say(f"[{method}] training {cfg.total_steps} steps -> {run}")
        train(cfg, run, force=True)
        train_s = time.perf_counter() - tick
        tick = time.perf_counter()
        summary = falsify_run(run, runs=args.falsify_runs, budget=args.falsify_budget, force=True)
        falsify_s = time.perf_counter() - tick
        _say(
            f"[{method}] falsifier broke {summary['n_falsified']}/{summary['n_runs']} runs "
            f"(min robustness {summary['min_robustness']:.3g}) in {falsify_s:.1f} s"
        )
        tick = time.perf_counter()
        metrics = {s: evaluate_run(run, s) for s in ("test", "random")}
        _say(f"[{method}] evaluated on test and random sets in {time.perf_counter() - tick:.1f} s")
        rows.append((method, train_s, summary, metrics))
    runs = find_runs([out])
    report = write_report([out], out / "report", force=True)  # the demo reruns in place
    print("\nBA, average rate of unsafe behaviours (test split, 28,037 scenarios; Table II shape)")
    print(rate_table(runs, "test"))
    print("BA, average rate of unsafe behaviours (random scenarios; Table III shape)")
    print(rate_table(runs, "random"))
    print("| Method | train s | falsified runs | min robustness | test reward | test violations |")
    print("|---|---|---|---|---|---|")
    for method, train_s, summary, metrics in rows:
        m = metrics["test"]
        print(
            f"| {method.upper()} | {train_s:.0f} | {summary['n_falsified']}/{summary['n_runs']} | "
            f"{summary['min_robustness']:.3g} | {m['mean_reward']:.4f} | "
            f"{m['mean_safe_distance_violations']:.2f} |"
        )
    print(f"\nrun folders: {out}/ba_ppo, {out}/ba_frarl (config, checkpoints, curves, evaluation)")
    print(f"counterexamples: {out}/ba_*/falsification/run_*/ (mtlfalsify check trace.csv spec.mtl)")
    print(f"report and learning-curve plots: {report} and {report.parent}/curves_ba_*.png")
    print(f"total wall time: {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
