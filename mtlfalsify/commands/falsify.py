"""``mtlfalsify falsify --system NAME --spec SPEC``: search for a counterexample.

Runs ``--runs`` independent falsification runs (seeds ``S, S+1, ...``) of one spec on a
built-in system (``chasing-cars``) or any ``package.module:Class`` whose instances have
``simulate`` and ``default_search_space()``. Progress (best robustness so far) goes to stderr,
a summary table to stdout; ``--out DIR`` saves each run (result.json, trace.csv, spec.mtl).
Exit status: 1 if some run falsified the spec, 0 if none did within the budget, 2 on bad input
(an exception raised by the code of a ``module:Class`` system of the user's included: see
:class:`mtlfalsify.systems.UserCode`).

Limits: ``--runs`` at most :data:`MAX_RUNS`; ``--workers K`` starts ``min(K, --runs)``
processes, with K at most :data:`WORKERS_PER_CPU` per CPU this process may use (Ray tasks in
flight with ``--backend ray``: at most :data:`MAX_RUNS`); ``--seed + --runs - 1`` at most
:data:`MAX_SEED`; ``--connect-timeout`` at most
:data:`~mtlfalsify.ray_backend.MAX_CONNECT_TIMEOUT` seconds. The worker processes are
terminated when the command fails or is interrupted, and (on Linux) when it dies.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import secrets
import shutil
import signal
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from mtlfalsify.errors import (
    ConfigError,
    MissingDependencyError,
    MtlError,
    SpecError,
    UnknownNameError,
    WriteError,
)
from mtlfalsify.ray_backend import MAX_CONNECT_TIMEOUT
from mtlfalsify.spec import Spec, load_all
from mtlfalsify.systems import SYSTEMS, UserCode, load_system

# The falsification machinery (scipy.interpolate, the falsifiers) is imported when the command
# runs, not when the CLI builds its parsers, so `mtlfalsify check` does not pay for it.
if TYPE_CHECKING:
    from mtlfalsify.falsify.base import FalsificationResult
    from mtlfalsify.falsify.space import SearchSpace

#: The most runs one command makes: their results (best traces included) stay in memory.
MAX_RUNS = 10_000
#: ``--workers`` may be at most this many times the CPUs this process may use (local backend).
WORKERS_PER_CPU = 4
#: The largest seed a run may get (``--seed + --runs - 1``): numpy's generators take any
#: non-negative integer, and this one still fits the int64 of every reader of result.json.
MAX_SEED = 2**63 - 1


def cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def max_workers(backend: str) -> int:
    """The largest ``--workers`` of ``backend``: processes here, or Ray tasks in flight."""
    return WORKERS_PER_CPU * cpus() if backend == "local" else MAX_RUNS


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``falsify`` sub-parser (its ``func`` is :func:`run`)."""
    parser = subparsers.add_parser(
        "falsify",
        help="search for inputs that violate a spec",
        description="Falsify SPEC on a system. Exit status: 1 falsified (by any run), "
        "0 not falsified within the budget, 2 bad input.",
    )
    parser.add_argument(
        "--system",
        required=True,
        metavar="NAME|module:Class",
        help=f"built-in system ({', '.join(SYSTEMS)}) or an importable class",
    )
    parser.add_argument("--spec", required=True, metavar="SPEC", help=".mtl file")
    parser.add_argument("--spec-name", metavar="NAME", help="the spec of the file (if several)")
    parser.add_argument(
        "--method",
        default="cross-entropy",
        metavar="NAME",
        help="falsifier (default: cross-entropy; built in: uniform, montecarlo, cross-entropy, "
        "gradient (a differentiable system: chasing-cars, or a class with simulate_torch; "
        "the torch extra), plus plugins of the entry-point group mtlfalsify.falsifiers)",
    )
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="falsifier option (VALUE read as JSON, else a string); repeat for several",
    )
    parser.add_argument("--budget", type=int, default=1000, help="simulations per run")
    parser.add_argument(
        "--max-time",
        type=float,
        metavar="SECONDS",
        help="wall-time budget per run beside --budget (checked after each round)",
    )
    parser.add_argument("--runs", type=int, default=1, help="independent runs (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of run 1 (run i: seed + i - 1)")
    parser.add_argument(
        "--instance", type=int, help="the system's input instance (chasing-cars: 1 or 2, default 2)"
    )
    corners = parser.add_mutually_exclusive_group()
    corners.add_argument(
        "--corners",
        type=int,
        metavar="N",
        help="simulate N structured extremes of the input box first (signal corners: every "
        "input held at a bound; faces: one input at a bound, the others at mid; then random "
        "vertices), inside the budget; default: 2^m corners + 2m faces + 2^m vertices for m "
        "inputs and initial states, at most half the budget",
    )
    corners.add_argument(
        "--no-corners",
        dest="corners",
        action="store_const",
        const=0,
        help="no corner phase: the falsifier proposes from the first simulation",
    )
    parser.add_argument(
        "--keep-searching",
        action="store_true",
        help="spend the whole budget minimising robustness (default: stop when falsified)",
    )
    parser.add_argument("--out", metavar="DIR", help="save results here (DIR/run-i if --runs > 1)")
    parser.add_argument("--force", action="store_true", help="let --out/--plot overwrite")
    parser.add_argument(
        "--plot",
        metavar="OUT.png",
        help="draw the best run's inputs, outputs and thresholds and every run's convergence",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="K",
        help=f"run the runs in min(K, --runs) processes (K at most {WORKERS_PER_CPU} per CPU)",
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: this machine's processes (default); ray: Ray tasks on a cluster, the "
        "results returned to this process (--workers: tasks in flight)",
    )
    parser.add_argument(
        "--address",
        metavar="ADDR",
        help="Ray cluster HOST:PORT or ray://HOST:PORT (default: start a local Ray instance)",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the Ray cluster (default 10)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the falsification runs; print a summary; return 1 if any run falsified, else 0."""
    from mtlfalsify.falsify.registry import get_falsifier, parse_options

    _check_numbers(args)
    if args.address is not None and args.backend != "ray":
        raise ConfigError("--address applies only together with --backend ray")
    if args.force and args.out is None and args.plot is None:
        raise ConfigError("--force applies only together with --out or --plot")
    _check_plot(args.plot, force=args.force)
    options = parse_options(args.option)
    falsifier = get_falsifier(args.method)  # fail on an unknown name before any simulation
    spec = _select_spec(args.spec, args.spec_name)
    user = UserCode.of(_check_system_reference(args.system))
    system = load_system(args.system, differentiable=falsifier.needs_gradients)
    space = _search_space(system, args.system, args.instance, user)
    folders = _output_folders(args.out, args.runs, force=args.force)
    jobs = [
        dict(
            system=system,
            spec=spec,
            space=space,
            method=args.method,
            budget=args.budget,
            seed=args.seed + i,
            options=options,
            stop_on_falsification=not args.keep_searching,
            max_time=args.max_time,
            corners=args.corners,
        )
        for i in range(args.runs)
    ]
    if args.backend == "ray":
        results = _run_on_ray(jobs, args, progress=not args.no_progress)
    else:
        results = _run_jobs(jobs, args.workers, user, progress=not args.no_progress)
    _save_results(results, folders, force=args.force)
    print(summary_table(results))
    for folder in folders:
        print(f"wrote {folder}", file=sys.stderr)
    if args.plot is not None:
        from mtlfalsify.plot import save_figure

        best = min(results, key=lambda r: r.robustness)
        print(
            f"wrote {save_figure(best.plot(results), args.plot, force=args.force)}", file=sys.stderr
        )
    return 1 if any(r.falsified for r in results) else 0


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse out-of-range numbers before anything is loaded (argparse checked their types)."""
    if args.budget < 1:
        raise ConfigError(f"--budget must be a positive number of simulations, got {args.budget}")
    if not 1 <= args.runs <= MAX_RUNS:
        raise ConfigError(f"--runs must be a positive integer at most {MAX_RUNS}, got {args.runs}")
    limit = max_workers(args.backend)
    if not 1 <= args.workers <= limit:
        why = (
            f"{WORKERS_PER_CPU} per CPU, {cpus()} CPUs here"
            if args.backend == "local"
            else "Ray tasks in flight"
        )
        raise ConfigError(
            f"--workers must be a positive integer at most {limit} ({why}), got {args.workers}"
        )
    if not 0 <= args.seed <= MAX_SEED - (args.runs - 1):
        raise ConfigError(
            f"--seed must be a non-negative integer with --seed + --runs - 1 at most 2**63 - 1, "
            f"got {args.seed}"
        )
    from mtlfalsify.falsify.corners import MAX_CORNERS

    if args.corners is not None and not 0 <= args.corners <= MAX_CORNERS:
        raise ConfigError(
            f"--corners must be an integer in [0, {MAX_CORNERS:,}], got {args.corners}"
        )
    if args.max_time is not None and not (math.isfinite(args.max_time) and args.max_time > 0):
        raise ConfigError(
            f"--max-time must be a finite positive number of seconds, got {args.max_time}"
        )
    timeout = args.connect_timeout
    if not (math.isfinite(timeout) and 0 < timeout <= MAX_CONNECT_TIMEOUT):
        raise ConfigError(
            f"--connect-timeout must be a positive number of seconds at most "
            f"{MAX_CONNECT_TIMEOUT:g}, got {timeout}"
        )


def _check_plot(plot: str | None, *, force: bool) -> None:
    """Refuse a bad ``--plot`` before any simulation.

    No name, a folder, an existing file without ``--force``, a missing folder, or a suffix
    matplotlib cannot write (the checks :func:`mtlfalsify.plot.save_figure` makes at the end).
    """
    if plot is None:
        return
    if not plot:
        raise ConfigError("--plot needs a file name, such as counterexample.png")
    target = Path(plot)
    try:
        is_dir, taken = target.is_dir(), target.is_symlink() or target.exists()
        folder_ok = target.parent.is_dir()
    except OSError as exc:  # e.g. a name too long for the file system
        raise WriteError(f"cannot use this path: {exc.strerror or exc}", path=plot) from None
    if is_dir:
        raise ConfigError(f"--plot '{plot}' is a folder; give a file name, such as plot.png")
    if taken and not force:
        raise ConfigError(f"'{plot}' already exists; pass --force to overwrite it")
    if not folder_ok:
        raise ConfigError(f"cannot save '{plot}': directory '{target.parent}' does not exist")
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise MissingDependencyError("matplotlib", "plot") from None
    formats = FigureCanvasBase.get_supported_filetypes()
    if target.suffix.lstrip(".").lower() not in formats:
        raise ConfigError(
            f"cannot save a figure as '{target.name}': use one of the suffixes "
            f"{', '.join('.' + name for name in sorted(formats))}"
        )


def _select_spec(path: str, name: str | None) -> Spec:
    specs = load_all(path)
    if not specs:
        raise SpecError("the file defines no spec", path=path)
    if name is None:
        if len(specs) > 1:
            raise ConfigError(
                f"{path} defines several specs ({', '.join(specs)}); pick one with --spec-name"
            )
        return next(iter(specs.values()))
    if name not in specs:
        raise UnknownNameError("spec", name, specs)
    return specs[name]


def _check_system_reference(reference: str) -> str:
    """Return ``reference`` if it is a built-in name or ``dotted.module:Class``, else refuse it.

    Caught before the import, so ``':'``, ``'pkg.:X'`` or ``'.rel:X'`` is a usage error, not
    an internal one (importlib raises ValueError or TypeError for them).
    """
    if ":" not in reference:
        return reference  # a built-in name; load_system suggests the closest if unknown
    module, _, attribute = reference.partition(":")
    if all(part.isidentifier() for part in module.split(".")) and attribute.isidentifier():
        return reference
    raise ConfigError(
        f"--system '{reference}': expected a built-in system ({', '.join(SYSTEMS)}) or "
        "module:Class, such as mypackage.plants:Plant"
    )


def _search_space(
    system: object, reference: str, instance: int | None, user: UserCode | None
) -> SearchSpace:
    """The system's ``default_search_space(instance=...)``; the user's errors located."""
    from mtlfalsify.falsify.space import SearchSpace
    from mtlfalsify.systems import missing_arguments

    if not callable(getattr(system, "simulate", None)):
        raise ConfigError(f"system '{reference}' has no simulate(x0, inputs, times) method")
    make_space = getattr(system, "default_search_space", None)
    if make_space is None:
        raise ConfigError(
            f"system '{reference}' has no default_search_space(); give the search space through "
            "the Python API, mtlfalsify.falsify.falsify(system, spec, space)"
        )
    if not callable(make_space):
        raise ConfigError(
            f"system '{reference}': default_search_space is a {type(make_space).__name__}, "
            "not a method"
        )
    keywords = {} if instance is None else {"instance": instance}
    if keywords and missing_arguments(make_space, **keywords):
        raise ConfigError(
            f"--instance: the default_search_space() of system '{reference}' takes no "
            "instance argument"
        )
    if user is None:
        space = make_space(**keywords)
    else:
        space = user.call("default_search_space()", make_space, **keywords)
    if not isinstance(space, SearchSpace):
        raise ConfigError(f"{reference}.default_search_space() did not return a SearchSpace")
    return space


def _output_folders(out: str | None, runs: int, *, force: bool) -> list[Path]:
    """The result folders, refused up front (before any simulation) if they exist."""
    if out is None:
        return []
    if not out:
        raise ConfigError("--out needs a folder name")
    root = Path(out)
    try:
        exists, is_dir, is_link = root.exists(), root.is_dir(), root.is_symlink()
    except OSError as exc:  # e.g. a name too long for the file system
        raise WriteError(f"cannot use this path: {exc.strerror or exc}", path=out) from None
    if is_link and not exists:
        raise ConfigError(
            f"--out {root}: a symbolic link to a missing path ({os.readlink(root)}); "
            "remove it or give another folder"
        )
    if exists and not is_dir:  # --force replaces our files in a folder, never a file
        raise ConfigError(f"--out {root}: exists and is not a folder")
    if exists and not force:
        raise ConfigError(f"{root}: output folder exists; refusing to overwrite it without --force")
    _check_writable(root)
    return [root] if runs == 1 else [root / f"run-{i + 1}" for i in range(runs)]


def _save_results(results: list[FalsificationResult], folders: list[Path], *, force: bool) -> None:
    """Save run i into ``folders[i]``; the runs of a new ``--out DIR`` appear all or none.

    One run, or ``--force`` into an existing DIR, saves folder by folder (each one atomic, see
    :meth:`~mtlfalsify.falsify.base.FalsificationResult.save`). Several runs into a new DIR are
    saved into a staging folder beside it, renamed to DIR at the end: a full disk at run 3
    leaves no DIR holding runs 1 and 2 only.
    """
    if not folders:  # no --out
        return
    root = folders[0].parent if len(folders) > 1 else None
    if root is None or root.exists():
        for result, folder in zip(results, folders, strict=True):
            result.save(folder, force=force)
        return
    staging = root.parent / f".{root.name}.{secrets.token_hex(6)}.tmp"
    try:
        for result, folder in zip(results, folders, strict=True):
            try:
                result.save(staging / folder.name)
            except WriteError as error:  # name the path the user asked for, not the staging one
                shown = error.path.replace(str(staging), str(root), 1)
                raise WriteError(error.message, path=shown) from None
        try:
            os.rename(staging, root)
        except OSError as exc:
            raise WriteError(f"cannot write: {exc.strerror or exc}", path=str(root)) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _check_writable(root: Path) -> None:
    """Refuse ``--out`` before any simulation if its nearest existing folder cannot be written.

    A file is created there and removed at once; a read-only folder or file system fails here,
    not after the whole budget has been spent.
    """
    folder = root if root.is_dir() else root.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise WriteError(f"cannot write here: {exc.strerror or exc}", path=str(root)) from None


def _run_jobs(
    jobs: list[dict[str, Any]], workers: int, user: UserCode | None, *, progress: bool
) -> list[FalsificationResult]:
    """Run the jobs here (one worker) or in ``min(workers, len(jobs))`` processes.

    The results come in the jobs' order. The pool is shut down in every case: as soon as a run
    fails (whichever finishes first) or the command is interrupted, the pending runs are
    cancelled and the worker processes terminated, not waited for.
    """
    from tqdm import tqdm

    workers = min(workers, len(jobs))
    if workers == 1:
        results = []
        for i, job in enumerate(jobs):
            with tqdm(
                total=job["budget"],
                desc=f"run {i + 1}/{len(jobs)}",
                unit="sim",
                file=sys.stderr,
                disable=None if progress else True,
                leave=False,
            ) as bar:

                def update(used: int, best: float, bar: tqdm = bar) -> None:
                    bar.update(used - bar.n)
                    bar.set_postfix(best=f"{best:.4g}")

                results.append(_run_one(job, user, update))
        return results
    # A forkserver's workers are its children, not ours: no parent check for them.
    parent = os.getpid() if multiprocessing.get_start_method() in ("fork", "spawn") else None
    pool = ProcessPoolExecutor(
        max_workers=workers, initializer=_exit_with_parent, initargs=(parent,)
    )
    finished = False
    try:
        futures = {pool.submit(_run_one, job, user): i for i, job in enumerate(jobs)}
        results: list[Any] = [None] * len(jobs)
        with tqdm(
            total=len(jobs), desc="runs", file=sys.stderr, disable=None if progress else True
        ) as bar:
            for future in as_completed(futures):  # the first failure, not the first run's end
                results[futures[future]] = future.result()
                bar.update(1)
        finished = True
        return results
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _run_one(
    job: dict[str, Any], user: UserCode | None, progress: Any = None
) -> FalsificationResult:
    """``falsify(**job)``; an exception that passed through the user's system code is theirs.

    Runs in a worker process too, so the :class:`~mtlfalsify.systems.UserCodeError` (which
    pickles) is made where the traceback still exists. An exception raised by mtlfalsify's
    own code with no frame of the user's on the way is raised as it is (an internal error).
    """
    from mtlfalsify.falsify.run import falsify

    try:
        return cast("FalsificationResult", falsify(**job, progress=progress))  # one run
    except MtlError:
        raise
    except (Exception, SystemExit) as exc:
        error = None if user is None else user.error(exc, anywhere=False)
        if error is None:
            raise
        raise error from exc


def _exit_with_parent(parent: int | None) -> None:
    """Pool initializer: on Linux, the worker gets SIGTERM when its parent process dies.

    A killed command (SIGKILL, the OOM killer) runs no ``finally``; without this its workers
    would wait on their task queue forever. ``parent``: the command's pid, to catch a parent
    that died before ``prctl`` took effect (None: the workers' parent is a forkserver).
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # no prctl: best effort only
        return
    if parent is not None and os.getppid() != parent:  # died before prctl took effect
        os._exit(1)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the pending runs and terminate the workers, waiting for them to exit.

    ``shutdown(wait=False)`` alone leaves the running workers to finish their runs (minutes),
    and the executor has no public way to stop them before Python 3.14's
    ``terminate_workers()``: the processes are its ``_processes``.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=10)
        if process.is_alive():  # it ignores SIGTERM
            process.kill()
            process.join()
    if manager is not None:
        manager.join(timeout=10)


def _run_on_ray(
    jobs: list[dict[str, Any]], args: argparse.Namespace, *, progress: bool
) -> list[FalsificationResult]:
    """The runs as Ray tasks (:func:`mtlfalsify.ray_backend.falsify_on_ray`), in seed order."""
    from tqdm import tqdm

    from mtlfalsify.ray_backend import falsify_on_ray

    first = jobs[0]
    with tqdm(
        total=len(jobs), desc="runs", file=sys.stderr, disable=None if progress else True
    ) as bar:
        return falsify_on_ray(
            first["system"],
            first["spec"],
            first["space"],
            first["method"],
            first["budget"],
            first["seed"],
            first["options"],
            runs=len(jobs),
            workers=min(args.workers, len(jobs)),
            address=args.address,
            connect_timeout=args.connect_timeout,
            on_done=lambda _: bar.update(1),
            stop_on_falsification=first["stop_on_falsification"],
            max_time=first["max_time"],
        )


def summary_table(results: list[FalsificationResult]) -> str:
    """One line per run: seed, verdict, best robustness, simulations, wall time."""
    lines = [
        f"{'run':>4} {'seed':>6} {'falsified':>9} {'robustness':>12} {'sims':>6} {'time_s':>8}"
    ]
    for i, r in enumerate(results):
        sims = r.simulations_to_falsification if r.falsified else r.simulations
        seed = "-" if r.seed is None else r.seed
        verdict = "yes" if r.falsified else "no"
        lines.append(
            f"{i + 1:>4} {seed:>6} {verdict:>9} {r.robustness:>12.5g} {sims:>6} {r.wall_time:>8.2f}"
        )
    hits = sum(r.falsified for r in results)
    lines.append(f"falsified {hits}/{len(results)} runs")
    return "\n".join(lines)
