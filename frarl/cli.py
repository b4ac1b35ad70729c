"""The ``frarl`` command line: train, evaluate, falsify, sweep, report.

Exit codes (as ``mtlfalsify``): 0 success (``falsify``: no counterexample found), 1
``falsify`` found a counterexample or a ``sweep`` cell failed, 2 bad input (config, run
folder, arguments), 3 internal error (one line; ``--debug`` shows the traceback), 130
interrupted, 141 stdout closed (a pipe whose reader left). Data goes to stdout, progress and
diagnostics to stderr.

Examples::

    frarl train configs/ba_frarl.yaml --out runs/ba_frarl --seed 3
    frarl train --resume runs/ba_frarl
    frarl evaluate runs/ba_frarl --scenarios random --json
    frarl falsify runs/ba_frarl --runs 5 --budget 1000
    frarl sweep configs/ba_ppo.yaml --seeds 10 --systems ba,acc --workers 2 --out runs/sweep
    frarl sweep frarl/examples/pendulum.yaml --seeds 3 --methods ppo,frarl --out runs/pendulum
    frarl report runs/sweep --out reports/sweep
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import traceback
from collections.abc import Callable, Sequence

from frarl.world_options import add_world_options, given_options
from mtlfalsify.cli import silence_stdout
from mtlfalsify.errors import ConfigError, MtlError


def _at_least(lo: int) -> Callable[[str], int]:
    """An argparse ``type`` for integers >= ``lo`` (argparse names the flag in its error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    return parse


def _positive_float(text: str) -> float:
    """An argparse ``type`` for finite floats > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


#: The shell's codes for a run stopped by Ctrl-C (128 + SIGINT) and for a closed pipe
#: (128 + SIGPIPE: ``frarl evaluate RUN --json | head -1``), as ``mtlfalsify``'s.
EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 130, 141

POSITIVE = _at_least(1)
SEED = _at_least(0)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="frarl", description="Falsification-based robust RL (PPO, RARL, FRARL) on BA/ACC."
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    # --debug is also accepted after the subcommand; SUPPRESS keeps the top-level value when
    # the subcommand does not repeat it
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
    )
    # where independent jobs run (sweep cells, falsifier runs)
    parallel = argparse.ArgumentParser(add_help=False)
    parallel.add_argument(
        "--workers", type=POSITIVE, default=1, help="jobs at once (processes or Ray tasks)"
    )
    parallel.add_argument("--backend", choices=("local", "ray"), default="local")
    parallel.add_argument("--address", help="Ray cluster address (backend ray; default: local Ray)")
    parallel.add_argument(
        "--connect-timeout",
        type=_positive_float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the Ray cluster at --address (default 10)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    command = functools.partial(sub.add_parser, parents=[common])

    p = command("train", help="train a run (or --resume a killed one)")
    p.add_argument("config", nargs="?", help="YAML config (configs/*.yaml)")
    p.add_argument("--out", help="run folder to create, e.g. runs/NAME")
    p.add_argument("--resume", metavar="RUN", help="continue the run in folder RUN")
    p.add_argument("--seed", type=SEED, help="override the config's seed")
    p.add_argument("--steps", type=POSITIVE, help="override the config's total_steps")
    p.add_argument("--force", action="store_true", help="overwrite an existing run folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-final-eval",
        action="store_true",
        help="skip the evaluation on the full test and random sets after training",
    )

    p = command("evaluate", help="evaluate a run's policy on test or random scenarios")
    p.add_argument("run", help="run folder")
    p.add_argument("--scenarios", choices=("test", "random"), default="test")
    p.add_argument("--n", type=POSITIVE, help="evaluate on a fixed subset of N scenarios")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON")
    add_world_options(p, "evaluate")

    p = command("falsify", help="falsify a run's deterministic policy", parents=[common, parallel])
    p.add_argument("run", help="run folder")
    p.add_argument(
        "--runs", type=POSITIVE, default=5, help="independent falsifier runs (default 5)"
    )
    p.add_argument("--budget", type=POSITIVE, help="simulations per run (default: the config's)")
    p.add_argument("--method", help="falsifier (default: the config's, cross-entropy)")
    add_world_options(p, "falsify")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--out", help="output folder (default RUN/falsification)")
    p.add_argument("--force", action="store_true", help="overwrite the output folder")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")

    p = command(
        "sweep",
        help="train and evaluate the grid systems x methods x seeds",
        parents=[common, parallel],
    )
    p.add_argument("config", help="base YAML config (hyper-parameters shared by all cells)")
    p.add_argument("--out", required=True, help="sweep folder")
    p.add_argument("--seeds", type=POSITIVE, default=10)
    p.add_argument("--methods", default="ppo,rarl,frarl")
    p.add_argument(
        "--systems", help="car following: ba,acc (default both); a config on env.id has none"
    )
    p.add_argument("--steps", type=POSITIVE, help="override total_steps of every cell")

    p = command("report", help="Markdown tables and learning-curve PNGs of runs")
    p.add_argument("runs", nargs="+", help="run folders or folders containing runs")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--force", action="store_true", help="replace an existing report")
    return parser


def _train(args: argparse.Namespace) -> int:
    from frarl.training.config import load_config, override
    from frarl.training.post import evaluate_run
    from frarl.training.run_folder import RunFolder
    from frarl.training.trainer import resume, train
    from frarl.training.world import world_of

    progress = not args.no_progress
    if args.resume:
        if args.config or args.out:
            raise ConfigError("--resume RUN takes no CONFIG or --out (the run keeps its config)")
        out = resume(args.resume, progress=progress)
    else:
        if not args.config or not args.out:
            raise ConfigError("train needs CONFIG and --out RUN (or --resume RUN)")
        cfg = override(
            load_config(args.config),
            seed=args.seed,
            total_steps=args.steps,
            where="command line",
            labels={"seed": "--seed", "total_steps": "--steps"},
        )
        out = train(cfg, args.out, force=args.force, progress=progress)
    if not args.no_final_eval:  # the run's own sets (a user env: test, where it can be tested)
        saved = load_config(RunFolder(out).config)
        world = world_of(saved)
        for scenarios in world.evaluation_sets(saved):
            print(world.metrics_line(scenarios, evaluate_run(out, scenarios)))
    print(f"run folder: {out}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from frarl.training.post import evaluate_run
    from frarl.training.run_folder import RunFolder
    from frarl.training.world import world_of

    metrics = evaluate_run(args.run, args.scenarios, n=args.n, **given_options(args, "evaluate"))
    if args.json:
        print(json.dumps(metrics, indent=2, allow_nan=False))
    else:
        world = world_of(RunFolder(Path(args.run)).read_config())
        print(world.metrics_line(args.scenarios, metrics))
    return 0


def _falsify(args: argparse.Namespace) -> int:
    from frarl.training.post import falsify_run

    summary = falsify_run(
        args.run,
        runs=args.runs,
        budget=args.budget,
        method=args.method,
        seed=args.seed,
        folder=args.out,
        force=args.force,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        connect_timeout=args.connect_timeout,
        **given_options(args, "falsify"),
    )
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(
            f"falsified {summary['n_falsified']}/{summary['n_runs']} runs "
            f"({summary['method']}, budget {summary['budget']}), min robustness "
            f"{summary['min_robustness']:.4g}, {summary['simulations']} simulations, "
            f"{summary['wall_time_s']:.1f} s"
        )
    return 1 if summary["n_falsified"] else 0


def _sweep(args: argparse.Namespace) -> int:
    """Run a sweep: 0 every cell finished, 1 a cell failed (the others kept and reported).

    2: bad input, or no cell finished and every failure was bad input (SweepFailed).
    """
    from pathlib import Path

    from frarl.sweep import SweepFailed, plan_sweep, run_sweep
    from frarl.training.config import load_config

    tasks = plan_sweep(
        load_config(args.config),
        args.out,
        seeds=args.seeds,
        methods=args.methods,
        systems=args.systems,
        total_steps=args.steps,
        steps_label="--steps",
        name=Path(args.config).stem,
    )
    print(f"sweep: {len(tasks)} runs on {args.workers} worker(s) ({args.backend})", file=sys.stderr)
    code = 0
    try:
        report = run_sweep(
            tasks,
            args.out,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            connect_timeout=args.connect_timeout,
        )
    except SweepFailed as failed:
        report, code = failed.report, failed.exit_code
        print(f"frarl sweep: error: {failed}", file=sys.stderr)
    if report is not None:
        print(report.read_text(encoding="utf-8"))
        print(f"report: {report}")
    return code


def _report(args: argparse.Namespace) -> int:
    from frarl.reporting import write_report

    report = write_report(args.runs, args.out, force=args.force)
    print(report.read_text(encoding="utf-8"))
    print(f"report: {report}")
    return 0


COMMANDS = {
    "train": _train,
    "evaluate": _evaluate,
    "falsify": _falsify,
    "sweep": _sweep,
    "report": _report,
}


#: The packages of the ``rl`` extra (``pip install 'mtlfalsify[rl]'``): import name -> name on PyPI.
RL_PACKAGES = {"torch": "torch", "gymnasium": "gymnasium", "stable_baselines3": "stable-baselines3"}


def missing_rl_dependency(exc: ImportError) -> str | None:
    """The message for an ImportError of a package of the ``rl`` extra, else None.

    ``exc.name`` is the module that failed (``stable_baselines3.common`` when only the
    package is blocked); a missing dependency of one of those packages is not reported here.
    """
    name = (getattr(exc, "name", None) or "").split(".")[0]
    if name not in RL_PACKAGES:
        return None
    return (
        "this needs the rl extra (gymnasium, stable-baselines3, torch), and "
        f"{RL_PACKAGES[name]} cannot be imported ({exc}): pip install 'mtlfalsify[rl]'"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``frarl`` command line; return the exit code (see the module docstring)."""
    try:
        args = _build_parser().parse_args(argv)
    except SystemExit as exc:  # usage errors (argparse printed them) are exit 2, --help is 0
        return exc.code if isinstance(exc.code, int) else 2
    try:
        code = COMMANDS[args.command](args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's final flush
        return code
    except MtlError as exc:
        print(f"frarl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("frarl: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `frarl evaluate RUN | head -1`: the reader left, as mtlfalsify
        silence_stdout()
        return EXIT_BROKEN_PIPE
    except Exception as exc:  # the CLI's last line of defence: one line, no traceback
        missing = missing_rl_dependency(exc) if isinstance(exc, ImportError) else None
        if missing is not None:  # a package of the rl extra is missing: an install, not a bug
            print(f"frarl {args.command}: error: {missing}", file=sys.stderr)
            return 2
        if args.debug:
            traceback.print_exc()
        print(
            f"frarl {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    raise SystemExit(main())
