"""`mtlfalsify falsify` against a hostile user: bounded workers, no orphans, exit 2 not 3.

Every bad number, path or system of the user's own is exit 2 with a located message; only a
bug of mtlfalsify itself is exit 3 ("internal error"). ``--workers K`` starts min(K, --runs)
processes, and none outlives the command (failed, interrupted or killed).
"""

from __future__ import annotations

import itertools
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
from concurrent.futures import Future
from pathlib import Path
from typing import ClassVar

import pytest

from mtlfalsify import cli
from mtlfalsify.commands import falsify as command
from mtlfalsify.errors import ConfigError
from mtlfalsify.systems import UserCode, UserCodeError, load_system

REPO = Path(__file__).resolve().parents[2]
_names = itertools.count()

#: A fast batched system: y = k * u, never below 0, so ``G (y > -1)`` is never violated.
PLANT = """\
import os
import time
import numpy as np
from mtlfalsify.trace import Trace
from mtlfalsify.falsify.space import InputSignal, SearchSpace


class Plant:
    def default_search_space(self, instance=1):
        return SearchSpace({"k": (0.0, 1.0)}, {"u": InputSignal((0, 1), 2, "linear")},
                           horizon=1.0, dt=0.5)

    def simulate(self, x0, inputs, times):
        return Trace(times, {"y": x0["k"][:, None] * inputs["u"]})
"""


def _module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, body: str, stem: str = "plant") -> str:
    """Write a module of the user's (PLANT + body) on sys.path; return its unique name."""
    name = f"user_{stem}_{os.getpid()}_{next(_names)}"
    (tmp_path / f"{name}.py").write_text(PLANT + textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    return name


def _line_of(tmp_path: Path, module: str, marker: str) -> int:
    """The 1-based line of ``marker`` in the user's module."""
    lines = (tmp_path / f"{module}.py").read_text().splitlines()
    return next(i for i, line in enumerate(lines, 1) if marker in line)


@pytest.fixture
def spec(tmp_path: Path) -> str:
    path = tmp_path / "never.mtl"
    path.write_text("spec Never = G (y > -1)\n")
    return str(path)


def falsify(*argv: str) -> int:
    return cli.main(["falsify", "--no-progress", *argv])


# ---------------------------------------------------------------- 1. workers


class _FakePool:
    """Stands in for ProcessPoolExecutor: records max_workers, runs the jobs inline."""

    made: ClassVar[list[int]] = []

    def __init__(self, max_workers: int, **_: object) -> None:
        self.made.append(max_workers)

    def submit(self, function, *args, **kwargs) -> Future:
        future: Future = Future()
        future.set_result(function(*args, **kwargs))
        return future

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


@pytest.mark.parametrize(
    ("workers", "runs", "processes"),
    [(300, 2, [2]), (3, 5, [3]), (2, 1, []), (1, 3, []), (8, 20, [8])],
)
def test_workers_start_at_most_one_process_per_run(
    workers, runs, processes, tmp_path, monkeypatch, spec
):
    monkeypatch.setattr(command, "cpus", lambda: 100)  # limit 400
    monkeypatch.setattr(command, "ProcessPoolExecutor", _FakePool)
    monkeypatch.setattr(_FakePool, "made", [])
    module = _module(tmp_path, monkeypatch, "")
    argv = ["--system", f"{module}:Plant", "--spec", spec, "--budget", "4"]
    assert falsify(*argv, "--runs", str(runs), "--workers", str(workers)) == 0
    assert _FakePool.made == processes


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "1000000"], "--workers must be a positive integer at most 8 (4 per CPU, 2 "),
        (["--workers", "9", "--runs", "9"], "at most 8"),
        (["--workers", "0"], "--workers must be a positive integer"),
        (["--workers", "-1"], "--workers must be a positive integer"),
        (["--workers", "10001", "--backend", "ray"], "at most 10000 (Ray tasks in flight)"),
    ],
)
def test_too_many_workers_is_refused_before_any_process(
    argv, message, monkeypatch, tmp_path, spec, capsys
):
    monkeypatch.setattr(command, "cpus", lambda: 2)

    def no_pool(*args, **kwargs):
        raise AssertionError("a pool was made")

    monkeypatch.setattr(command, "ProcessPoolExecutor", no_pool)
    module = _module(tmp_path, monkeypatch, "")
    assert falsify("--system", f"{module}:Plant", "--spec", spec, *argv) == 2
    assert message in capsys.readouterr().err


def test_the_limit_is_a_multiple_of_the_cpus():
    assert command.max_workers("local") == command.WORKERS_PER_CPU * command.cpus()
    assert command.max_workers("ray") == command.MAX_RUNS


#: Each simulating worker writes its pid into $PIDS; with $FAIL_FIRST the first one to start
#: raises and the others block (so a parent that waited for them would hang).
BLOCKING = """
class Blocking(Plant):
    def simulate(self, x0, inputs, times):
        folder = os.environ["PIDS"]
        with open(os.path.join(folder, str(os.getpid())), "w"):
            pass
        if os.environ.get("FAIL_FIRST"):
            try:
                os.close(os.open(os.path.join(folder, "first"), os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                pass
            else:
                while len([n for n in os.listdir(folder) if n.isdigit()]) < 2:
                    time.sleep(0.05)
                raise RuntimeError("plant exploded")  # FAILS HERE
        time.sleep(600)
        return super().simulate(x0, inputs, times)
"""


def _pids(folder: Path) -> list[int]:
    return [int(p.name) for p in folder.iterdir() if p.name.isdigit()]


def _gone(pid: int) -> bool:
    """The process does not exist or is a zombie (dead, not yet reaped by its new parent)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def _wait_until(condition, limit: float = 60.0) -> bool:
    """Poll ``condition`` (a hang guard, not a timing assertion)."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


def _kill_all(process: subprocess.Popen, pids: Path) -> None:
    """Clean up after a failed test: the command and the workers it started."""
    if process.poll() is None:
        process.kill()
        process.wait()
    for pid in _pids(pids):
        if not _gone(pid):
            os.kill(pid, signal.SIGKILL)


def _cli(tmp_path: Path, module: str, spec: str, **env: str) -> subprocess.Popen:
    argv = [sys.executable, "-m", "mtlfalsify", "falsify", "--no-progress"]
    argv += ["--system", f"{module}:Blocking", "--spec", spec, "--budget", "4"]
    argv += ["--runs", "3", "--workers", "2"]
    environment = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}", **env}
    # files, not pipes: orphaned workers would hold a pipe open and hang communicate()
    with open(tmp_path / "stderr", "wb") as err:
        return subprocess.Popen(
            argv, cwd=tmp_path, env=environment, stdout=subprocess.DEVNULL, stderr=err
        )


@pytest.mark.slow
@pytest.mark.timeout(240)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_failed_run_terminates_the_other_workers(tmp_path, monkeypatch, spec):
    module = _module(tmp_path, monkeypatch, BLOCKING)
    pids = tmp_path / "pids"
    pids.mkdir()
    process = _cli(tmp_path, module, spec, PIDS=str(pids), FAIL_FIRST="1")
    try:
        process.wait(timeout=200)  # waiting for the blocked worker: 600 s
    finally:
        _kill_all(process, pids)
    err = (tmp_path / "stderr").read_text()
    assert process.returncode == 2, err
    assert "simulate() raised RuntimeError: plant exploded" in err
    assert len(_pids(pids)) == 2
    assert _wait_until(lambda: all(_gone(pid) for pid in _pids(pids)))


@pytest.mark.slow
@pytest.mark.timeout(240)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl, /proc")
def test_workers_die_with_a_killed_command(tmp_path, monkeypatch, spec):
    module = _module(tmp_path, monkeypatch, BLOCKING)
    pids = tmp_path / "pids"
    pids.mkdir()
    process = _cli(tmp_path, module, spec, PIDS=str(pids))
    try:
        assert _wait_until(lambda: len(_pids(pids)) == 2, limit=180)
        process.kill()  # SIGKILL: no finally runs in the command
        process.wait()
        assert _wait_until(lambda: all(_gone(pid) for pid in _pids(pids)))
    finally:
        _kill_all(process, pids)


@pytest.mark.slow
@pytest.mark.timeout(240)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_an_interrupt_terminates_the_workers(tmp_path, monkeypatch, spec, capsys):
    module = _module(tmp_path, monkeypatch, BLOCKING)
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("PIDS", str(pids))

    def interrupt_once_both_simulate(*_):
        if len(_pids(pids)) == 2:
            signal.setitimer(signal.ITIMER_REAL, 0)
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt_once_both_simulate)
    signal.setitimer(signal.ITIMER_REAL, 0.2, 0.2)
    try:
        argv = ["--system", f"{module}:Blocking", "--spec", spec, "--budget", "4"]
        assert falsify(*argv, "--runs", "3", "--workers", "2") == 130
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert "interrupted" in capsys.readouterr().err
    assert len(_pids(pids)) == 2
    assert all(_gone(pid) for pid in _pids(pids))  # terminated and joined before returning


# ------------------------------------------------------------- 2. numbers


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-1"], "--seed must be a non-negative integer"),
        (["--seed", str(2**63)], "at most 2**63 - 1, got 9223372036854775808"),
        (["--seed", str(2**63 - 1), "--runs", "2"], "--seed + --runs - 1 at most 2**63 - 1"),
        (["--connect-timeout", "inf"], "--connect-timeout must be a positive number"),
        (["--connect-timeout", "1e300"], "at most 86400, got 1e+300"),
        (["--connect-timeout", "nan"], "--connect-timeout must be a positive number"),
        (["--connect-timeout", "-1"], "--connect-timeout must be a positive number"),
        (["--connect-timeout", "0"], "--connect-timeout must be a positive number"),
        (
            ["--backend", "ray", "--address", "127.0.0.1:9", "--connect-timeout", "inf"],
            "--connect-timeout must be a positive number",
        ),
        (["--max-time", "inf"], "--max-time must be a finite positive number"),
        (["--max-time", "nan"], "--max-time must be a finite positive number"),
        (["--max-time", "0"], "--max-time must be a finite positive number"),
        (["--max-time", "-1"], "--max-time must be a finite positive number"),
        (["--runs", "0"], "--runs must be a positive integer at most 10000"),
        (["--runs", "10001"], "--runs must be a positive integer at most 10000"),
        (["--runs", str(10**12)], "--runs must be a positive integer at most 10000"),
        (["--budget", "0"], "--budget must be a positive number of simulations"),
        (["--budget", "-1"], "--budget must be a positive number of simulations"),
        (["--budget", "nan"], "invalid int value"),
        (["--seed", "1e3"], "invalid int value"),
    ],
)
def test_bad_numbers_exit_2(argv, message, tmp_path, monkeypatch, spec, capsys):
    module = _module(tmp_path, monkeypatch, "")
    assert falsify("--system", f"{module}:Plant", "--spec", spec, "--budget", "4", *argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "internal error" not in err


def test_the_largest_seeds_run(tmp_path, monkeypatch, spec, capsys):
    module = _module(tmp_path, monkeypatch, "")
    argv = ["--system", f"{module}:Plant", "--spec", spec, "--budget", "4", "--runs", "2"]
    assert falsify(*argv, "--seed", str(2**63 - 2)) == 0
    assert str(2**63 - 1) in capsys.readouterr().out


def test_the_python_api_refuses_a_negative_seed_and_an_infinite_timeout(bowl_problem):
    from mtlfalsify.falsify import falsify as run
    from mtlfalsify.ray_backend import connect_ray

    system, spec_, space = bowl_problem
    with pytest.raises(ConfigError, match="seed must be a non-negative integer, got -1"):
        run(system, spec_, space, method="uniform", budget=10, seed=-1)
    for timeout in (float("inf"), float("nan"), 0, -1.0, 1e300):
        with pytest.raises(ConfigError, match="--connect-timeout must be a positive number"):
            connect_ray("127.0.0.1:9", timeout, {})


# ------------------------------------------------------ 3. the user's code

#: (class body appended to the module, class name, the marker of the failing line, words)
USER_FAILURES = {
    "syntax error": (
        "class Broken(Plant)  # FAILS HERE\n    pass\n",
        "Broken",
        "importing module '{module}' raised SyntaxError",
    ),
    "exception at import": (
        "LIMITS = {'speed': 1}\nLIMIT = LIMITS['sped']  # FAILS HERE\n",
        "Plant",
        "importing module '{module}' raised KeyError: 'sped'",
    ),
    "missing dependency at import": (
        "import no_such_dependency_of_the_user  # FAILS HERE\n",
        "Plant",
        "cannot import system module '{module}': No module named 'no_such_dependency_of_the_user'",
    ),
    "exception in the constructor": (
        """
        class Licensed(Plant):
            def __init__(self):
                raise RuntimeError("licence server down")  # FAILS HERE
        """,
        "Licensed",
        "creating the system (Licensed()) raised RuntimeError: licence server down",
    ),
    "TypeError inside the constructor": (
        """
        class Typed(Plant):
            def __init__(self):
                self.n = len(5)  # FAILS HERE
        """,
        "Typed",
        "creating the system (Typed()) raised TypeError: object of type 'int' has no len()",
    ),
    "exception in default_search_space": (
        """
        class Spaceless(Plant):
            def default_search_space(self, instance=1):
                return {"k": 1}["x0"]  # FAILS HERE
        """,
        "Spaceless",
        "default_search_space() raised KeyError: 'x0'",
    ),
    "exception in simulate": (
        """
        def gain(k):
            return np.linalg.inv(np.zeros((2, 2)))  # FAILS HERE


        class Singular(Plant):
            def simulate(self, x0, inputs, times):
                return gain(x0["k"])
        """,
        "Singular",
        "simulate() raised LinAlgError: Singular matrix",
    ),
    "sys.exit in simulate": (
        """
        class Quitter(Plant):
            def simulate(self, x0, inputs, times):
                raise SystemExit(4)  # FAILS HERE
        """,
        "Quitter",
        "simulate() raised SystemExit (sys.exit(4))",
    ),
}


@pytest.mark.parametrize(
    ("case", "workers"),
    [(case, "1") for case in sorted(USER_FAILURES)]
    + [(case, "2") for case in sorted(USER_FAILURES) if "simulate" in case],  # in a worker
)
def test_an_error_in_the_users_code_is_exit_2_located(
    case, workers, tmp_path, monkeypatch, spec, capsys
):
    body, cls, words = USER_FAILURES[case]
    module = _module(tmp_path, monkeypatch, body)
    argv = ["--system", f"{module}:{cls}", "--spec", spec, "--budget", "4"]
    assert falsify(*argv, "--runs", workers, "--workers", workers) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err
    assert words.format(module=module) in err
    if not err.startswith("mtlfalsify: error: cannot import"):
        assert f"--system {module}:{cls}: " in err
    line = _line_of(tmp_path, module, "FAILS HERE")
    assert f"{tmp_path / module}.py:{line}:" in err


def test_an_error_in_simulate_torch_is_exit_2_located(tmp_path, monkeypatch, spec, capsys):
    pytest.importorskip("torch")
    body = """
    class Torch(Plant):
        def simulate_torch(self, x0, inputs, times):
            raise ValueError("no gradient here")  # FAILS HERE
    """
    module = _module(tmp_path, monkeypatch, body)
    argv = ["--system", f"{module}:Torch", "--spec", spec, "--budget", "4", "--method", "gradient"]
    assert falsify(*argv, "--no-corners") == 2  # (the corner phase would spend the 4 sims)
    err = capsys.readouterr().err
    assert "simulate_torch() raised ValueError: no gradient here" in err
    assert f"{module}.py:{_line_of(tmp_path, module, 'FAILS HERE')}:" in err


@pytest.mark.parametrize(
    ("body", "cls", "argv", "message"),
    [
        (
            "class NoInstance(Plant):\n    def default_search_space(self):\n        return 1\n",
            "NoInstance",
            ["--instance", "2"],
            "--instance: the default_search_space() of system",
        ),
        (
            "class Numb(Plant):\n    simulate = 3\n",
            "Numb",
            [],
            "has no simulate(x0, inputs, times) method",
        ),
        (
            "class Fixed(Plant):\n    default_search_space = 3\n",
            "Fixed",
            [],
            "default_search_space is a int, not a method",
        ),
        (
            "class Needs(Plant):\n    def __init__(self, gain):\n        pass\n",
            "Needs",
            [],
            "without arguments: missing a required argument: 'gain'",
        ),
    ],
)
def test_a_system_of_the_wrong_shape_is_exit_2(
    body, cls, argv, message, tmp_path, monkeypatch, spec, capsys
):
    module = _module(tmp_path, monkeypatch, body)
    assert falsify("--system", f"{module}:{cls}", "--spec", spec, "--budget", "4", *argv) == 2
    assert message in capsys.readouterr().err


def test_a_bug_of_mtlfalsify_stays_an_internal_error(tmp_path, monkeypatch, spec, capsys):
    """The user's system ran fine; our code after it failed: exit 3, not the user's fault."""
    from mtlfalsify.falsify import run

    def broken(*args, **kwargs):
        raise RuntimeError("bug in the monitor")

    monkeypatch.setattr(run, "_robustness", broken)
    module = _module(tmp_path, monkeypatch, "")
    assert falsify("--system", f"{module}:Plant", "--spec", spec, "--budget", "4") == 3
    assert "internal error: RuntimeError: bug in the monitor" in capsys.readouterr().err


def test_a_reference_into_mtlfalsify_is_never_the_users_code(monkeypatch, capsys):
    from mtlfalsify.resources import SPECS_DIR
    from mtlfalsify.systems import chasing_cars

    def broken(self):
        raise RuntimeError("bug in the constructor")

    monkeypatch.setattr(chasing_cars.ChasingCars, "__init__", broken)
    reference = "mtlfalsify.systems.chasing_cars:ChasingCars"
    assert UserCode.of(reference) is None
    assert UserCode.of("chasing-cars") is None
    assert falsify("--system", reference, "--spec", str(SPECS_DIR / "arch" / "CC1.mtl")) == 3
    assert "internal error: RuntimeError: bug in the constructor" in capsys.readouterr().err


def test_the_users_error_pickles_and_names_the_place(tmp_path, monkeypatch):
    module = _module(tmp_path, monkeypatch, "X = 1 / 0  # FAILS HERE\n")
    with pytest.raises(UserCodeError) as caught:
        load_system(f"{module}:Plant")
    copy = pickle.loads(pickle.dumps(caught.value))
    assert isinstance(copy, ConfigError)
    assert (copy.path, copy.line, str(copy)) == (
        str(tmp_path / f"{module}.py"),
        _line_of(tmp_path, module, "FAILS HERE"),
        str(caught.value),
    )


def test_a_module_beside_the_users_is_theirs_ours_and_the_stdlib_are_not(tmp_path, monkeypatch):
    module = _module(tmp_path, monkeypatch, "")
    load_system(f"{module}:Plant")
    user = UserCode(f"{module}:Plant")
    assert user.is_user_file(str(tmp_path / f"{module}.py"))
    assert user.is_user_file(str(tmp_path / "helpers.py"))
    assert not user.is_user_file(command.__file__)
    assert not user.is_user_file(os.__file__)
    assert not user.is_user_file(pytest.__file__)
    assert not user.is_user_file("<frozen importlib._bootstrap>")


# ------------------------------------------------------------- 4. paths

#: Simulating touches $SIMULATED: a path refused "before any simulation" leaves no such file.
MARKING = """
class Marking(Plant):
    def simulate(self, x0, inputs, times):
        open(os.environ["SIMULATED"], "w").close()
        return super().simulate(x0, inputs, times)
"""


@pytest.mark.parametrize(
    ("make", "argv", "message"),
    [
        ("file", ["--out", "{p}"], "--out {p}: exists and is not a folder"),
        ("file", ["--out", "{p}", "--force"], "--out {p}: exists and is not a folder"),
        ("file", ["--out", "{p}", "--force", "--runs", "2"], "exists and is not a folder"),
        ("dangling", ["--out", "{p}", "--force"], "a symbolic link to a missing path"),
        ("dangling", ["--out", "{p}"], "a symbolic link to a missing path"),
        ("file", ["--out", "{p}/sub"], "cannot write here: Not a directory"),
        ("", ["--out", "{long}"], "cannot use this path: File name too long"),
        ("", ["--out", ""], "--out needs a folder name"),
        ("dir", ["--plot", "{p}"], "is a folder"),
        ("dir", ["--plot", "{p}", "--force"], "is a folder"),
        ("file", ["--plot", "{p}"], "already exists; pass --force"),
        ("", ["--plot", ""], "--plot needs a file name"),
        ("", ["--plot", "{long}.png"], "cannot use this path: File name too long"),
        ("", ["--plot", "{p}/nowhere/x.png"], "does not exist"),
        ("", ["--plot", "{p}.xyz"], "use one of the suffixes"),
        ("", ["--plot", "{p}"], "use one of the suffixes"),
        ("dir", ["--force"], "--force applies only together with --out or --plot"),
    ],
)
def test_bad_output_paths_exit_2_before_any_simulation(
    make, argv, message, tmp_path, monkeypatch, spec, capsys
):
    pytest.importorskip("matplotlib")
    path = tmp_path / "target"
    if make == "file":
        path.write_text("mine")
    elif make == "dir":
        path.mkdir()
    elif make == "dangling":
        path.symlink_to(tmp_path / "missing")
    marker = tmp_path / "simulated"
    monkeypatch.setenv("SIMULATED", str(marker))
    module = _module(tmp_path, monkeypatch, MARKING)
    fill = {"p": str(path), "long": str(tmp_path / ("x" * 300))}
    argv = [a.format(**fill) for a in argv]
    assert falsify("--system", f"{module}:Marking", "--spec", spec, "--budget", "4", *argv) == 2
    err = capsys.readouterr().err
    assert message.format(**fill) in err
    assert "internal error" not in err
    assert not marker.exists()
    if make == "file":
        assert path.read_text() == "mine"


def test_force_with_plot_alone_overwrites_the_plot(tmp_path, monkeypatch, spec):
    pytest.importorskip("matplotlib")
    png = tmp_path / "plot.png"
    png.write_bytes(b"old")
    module = _module(tmp_path, monkeypatch, "")
    argv = ["--system", f"{module}:Plant", "--spec", spec, "--budget", "4", "--plot", str(png)]
    assert falsify(*argv, "--force") == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
