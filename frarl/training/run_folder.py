"""The layout of a run folder: one place that knows where a run keeps each of its files.

A run folder holds everything needed to resume, evaluate and report a training run::

    runs/NAME/
      config.yaml            resolved config (every field, defaults filled in)
      status.json            {"state": "running"|"finished", "steps": n, "method": ..., ...}
      progress.csv           SB3 logger output (train/*, rollout/*, falsifier/*, rarl/*, eval/*)
      curves.csv             learning curves: step, scenarios, reward, violations, rates
      model.zip              final protagonist policy (SB3 PPO.save)
      adversary.zip          final RARL adversary (rarl only)
      falsified_pool.npz     current FRARL scenario pool (frarl only)
      falsification_log.csv  one row per FRARL falsification round (cost, found, robustness)
      checkpoints/step_<n>/  resumable state at step n (see :mod:`frarl.training.checkpoint`)
      evaluation/<set>.json  final metrics (test, random; _hold/_reverse, _shield variants)
      falsification/         counterexamples found by ``frarl falsify`` (summary.json, run_<i>/)
      falsification_shield/  the same for ``frarl falsify --shield``
      tensorboard/           TensorBoard event files (``tensorboard: true``)
      .frarl-run             marker: this folder was created by frarl (``--force`` needs it)
      .frarl-lock            lock file: the process training the run holds ``flock`` on it

:data:`LAYOUT` describes every file and folder frarl writes there, at every depth (with the
temporary files a kill mid-write can leave). ``--force`` clears only a folder holding the
marker, refuses one holding anything else at any depth (notes in ``evaluation/``, a README in
``checkpoints/``), naming it, and then removes only what :data:`LAYOUT` describes, so a file
of the user's is never deleted.

A run folder holds no symbolic links and no special files (FIFOs, sockets, devices): frarl
writes none, and following one would read or write outside the folder (a planted
``.frarl-lock`` pointing at a file of the user's would be truncated, a planted ``evaluation``
link would receive ``test.json``). :meth:`RunFolder.read_status`, which every command that
opens a run calls first, checks the whole folder and refuses one with a link (exit 2, naming
it); ``--force`` counts a link as a file frarl did not write; and the files frarl changes in
place (the lock, the appended CSV logs) are opened with ``O_NOFOLLOW`` and must be regular
files with one name (no hard link to a file elsewhere).

One process at a time trains a run: :class:`RunLock` holds an exclusive ``fcntl.flock`` on
``.frarl-lock`` for as long as it trains; the kernel releases it when the process exits, so a
killed run leaves no stale lock behind.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import socket
import stat
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from frarl.output_folder import FILE, Layout, clear_layout, foreign_entries, scan
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError

STATUS_RUNNING = "running"
STATUS_FINISHED = "finished"
MARKER = ".frarl-run"
LOCK = ".frarl-lock"
#: The files of a checkpoint folder (:mod:`frarl.training.checkpoint`; ``rng.pkl``: format 1).
CHECKPOINT_FILES = (
    "model.zip",
    "adversary.zip",
    "pool.npz",
    "state.json",
    "rng.json",
    "episodes.npz",
    "logger.json",
    "manifest.json",
    "rng.pkl",
)

#: Top-level keys every ``config.yaml`` frarl ever wrote holds (a resolved config).
RUN_CONFIG_KEYS = ("method", "system", "seed", "total_steps", "ppo", "env")

_FALSIFY_RUN: Layout = {r"result\.json": FILE, r"trace\.csv": FILE, r"spec\.mtl": FILE}
#: What ``frarl falsify``'s output folder holds (``.run_<i>.<hex>.tmp``: the staging folder of
#: ``FalsificationResult.save``).
FALSIFICATION_LAYOUT: Layout = {
    r"summary\.json": FILE,
    r"run_[0-9]+": _FALSIFY_RUN,
    r"\.run_[0-9]+\.[0-9a-f]+\.tmp": _FALSIFY_RUN,
}
_CHECKPOINT: Layout = {re.escape(name): FILE for name in CHECKPOINT_FILES}
#: Every file and folder frarl writes in a run folder, at every depth.
LAYOUT: Layout = {
    **{
        re.escape(name): FILE
        for name in (
            "config.yaml",
            "status.json",
            "progress.csv",
            "curves.csv",
            "model.zip",
            "adversary.zip",
            "falsified_pool.npz",
            "falsification_log.csv",
            MARKER,
            LOCK,
        )
    },
    "checkpoints": {r"step_[0-9]+": _CHECKPOINT, r"step_[0-9]+\.tmp": _CHECKPOINT},
    "evaluation": {r"(test|random)(_(reverse|hold))?(_shield)?\.json": FILE},
    "falsification(_shield)?": FALSIFICATION_LAYOUT,
    "tensorboard": {r"events\.out\.tfevents\..+": FILE},
    # frarl.output_folder.staged_folder's staging folder and the old folder it set aside
    r"\.falsification(_shield)?\.[a-z0-9_]+": FALSIFICATION_LAYOUT,
    r"\.falsification(_shield)?\.old\.[a-z0-9_]+": {
        "falsification(_shield)?": FALSIFICATION_LAYOUT
    },
}


class RunLinkError(ConfigError):
    """A run folder holds a symbolic link or a special file, which frarl never follows."""


def _link_error(path: Path) -> RunLinkError:
    try:
        target = f" (to {os.readlink(path)})"
    except OSError:
        target = ""
    return RunLinkError(
        f"{path}: is a symbolic link{target}; frarl never reads or writes through a link in a "
        "run folder (it would reach outside it): put the file itself there or remove the link"
    )


def _special_error(path: Path) -> RunLinkError:
    return RunLinkError(
        f"{path}: is not a regular file or folder (a FIFO, socket or device); frarl reads and "
        "writes only regular files in a run folder: remove it"
    )


def refuse_links(root: Path) -> None:
    """Raise :class:`RunLinkError` naming the first symbolic link or special file under ``root``.

    ``root`` itself may be a link (it is the path the user chose); nothing below it may.
    """
    for path, kind in scan(root):
        if kind == "link":
            raise _link_error(path)
        if kind == "special":
            raise _special_error(path)


def refuse_link(path: Path) -> None:
    """Raise :class:`RunLinkError` if ``path`` is a symbolic link or a special file."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if stat.S_ISLNK(mode):
        raise _link_error(path)
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise _special_error(path)


def open_in_place(path: Path, flags: int, *, what: str = "open") -> int:
    """``os.open`` a run file that frarl changes in place, never through a link.

    ``O_NOFOLLOW`` refuses a symbolic link (and ``O_NONBLOCK`` a FIFO without a reader); the
    file must then be a regular file with a single name, so a hard link to a file elsewhere
    is refused too.

    Args:
        path: The file (created with the umask's permissions if ``flags`` has ``O_CREAT``).
        flags: ``os.O_*`` flags, e.g. ``os.O_WRONLY | os.O_APPEND | os.O_CREAT``.
        what: What the caller does, for the message (``cannot <what>: <reason>``).

    Returns:
        The open descriptor (blocking).

    Raises:
        RunLinkError: If ``path`` is a link, a special file or a file with several names.
        ConfigError: If it cannot be opened, with the OS's reason.
    """
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _link_error(path) from None
        if exc.errno == errno.ENXIO:  # a FIFO nobody reads
            raise _special_error(path) from None
        raise ConfigError(f"{path}: cannot {what}: {exc.strerror or exc}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
        os.close(fd)
        if not stat.S_ISREG(info.st_mode):
            raise _special_error(path)
        raise RunLinkError(
            f"{path}: has {info.st_nlink} names (a hard link); frarl changes a run's files in "
            "place only when they are the run's own: remove the extra name"
        )
    os.set_blocking(fd, True)
    return fd


def read_bytes(path: Path) -> bytes:
    """The bytes of a run file, never read through a link or from a special file.

    Raises:
        RunLinkError: If ``path`` is a link or a special file.
        ConfigError: If it cannot be read, with the OS's reason.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _link_error(path) from None
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as handle:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise _special_error(path)
        return handle.read()


def read_text(path: Path, what: str) -> str:
    """A run file as UTF-8 text (:func:`read_bytes`).

    Raises:
        ConfigError: If it is not UTF-8, naming the file, what it should be and the offset.
    """
    data = read_bytes(path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not {what}: byte {exc.start} is not UTF-8 text (the file is damaged)"
        ) from None


def read_json(path: Path, what: str) -> Any:
    """A run file's JSON (:func:`read_text`), or a :class:`ConfigError` at its line and column.

    Args:
        path: The file.
        what: What it should hold, for the message (``a run status``).
    """
    text = read_text(path, what)
    if not text.strip():
        raise ConfigError(f"{path}: not {what}: the file is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{path}:{exc.lineno}:{exc.colno}: not {what}: invalid JSON ({exc.msg})"
        ) from None


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_status(path: Path, status: Any) -> dict[str, Any]:
    """``status`` (read from ``path``) if it is a run status, else a ConfigError naming the key.

    A status is a JSON object with ``state`` ``running`` or ``finished``; ``steps`` and
    ``certified_step`` are integers >= 0 (the latter may be null), ``checkpoint``,
    ``method`` and ``system`` strings, ``wall_time_s`` a number.
    """
    if not isinstance(status, dict):
        raise ConfigError(
            f"{path}: not a run status: a JSON object is expected, got a {type(status).__name__}"
        )
    state = status.get("state")
    if state not in (STATUS_RUNNING, STATUS_FINISHED):
        raise ConfigError(
            f"{path}: 'state' must be '{STATUS_RUNNING}' or '{STATUS_FINISHED}', got {state!r}"
        )
    checks = {
        "steps": lambda v: _is_int(v) and v >= 0,
        "certified_step": lambda v: v is None or (_is_int(v) and v >= 0),
        "checkpoint": lambda v: isinstance(v, str),
        "method": lambda v: isinstance(v, str),
        "system": lambda v: isinstance(v, str),
        "wall_time_s": lambda v: _is_int(v) or isinstance(v, float),
    }
    for key, ok in checks.items():
        if key in status and not ok(status[key]):
            raise ConfigError(f"{path}: '{key}' has a wrong value: {status[key]!r}")
    return status


@dataclass(frozen=True)
class RunFolder:
    """Paths inside one run folder (no I/O on construction)."""

    root: Path

    @property
    def config(self) -> Path:
        """The resolved config, YAML."""
        return self.root / "config.yaml"

    @property
    def status_file(self) -> Path:
        """Run state and step count, JSON."""
        return self.root / "status.json"

    @property
    def progress_csv(self) -> Path:
        """SB3 logger CSV."""
        return self.root / "progress.csv"

    @property
    def curves_csv(self) -> Path:
        """Learning curves on the fixed evaluation subsets."""
        return self.root / "curves.csv"

    @property
    def model(self) -> Path:
        """Final protagonist policy."""
        return self.root / "model.zip"

    @property
    def adversary(self) -> Path:
        """Final RARL adversary policy."""
        return self.root / "adversary.zip"

    @property
    def pool(self) -> Path:
        """Current FRARL falsified-scenario pool."""
        return self.root / "falsified_pool.npz"

    @property
    def falsification_log(self) -> Path:
        """One row per FRARL falsification round."""
        return self.root / "falsification_log.csv"

    @property
    def checkpoints(self) -> Path:
        """Folder of resumable checkpoints."""
        return self.root / "checkpoints"

    @property
    def falsification_dir(self) -> Path:
        """Counterexamples saved by ``frarl falsify``."""
        return self.root / "falsification"

    @property
    def marker(self) -> Path:
        """The marker that says frarl created this folder."""
        return self.root / MARKER

    def evaluation(self, scenarios: str) -> Path:
        """Final metrics on scenario set ``scenarios`` (``test`` or ``random``)."""
        return self.root / "evaluation" / f"{scenarios}.json"

    def read_status(self) -> dict[str, Any]:
        """Return status.json after checking the folder holds no link (:func:`refuse_links`).

        Every command that opens a run calls this first, so none of them reads or writes
        through a link planted in the folder.

        Raises:
            ConfigError: If this is not a run folder, status.json is not a run status
                (:func:`check_status`, naming the file and the key), or the folder holds a
                symbolic link or special file (:class:`RunLinkError`, naming it).
        """
        refuse_links(self.root)
        if not self.status_file.is_file():
            raise ConfigError(f"{self.root}: not a frarl run folder (no status.json)")
        path = self.status_file
        return check_status(path, read_json(path, "a run status"))

    def write_status(self, **fields: Any) -> None:
        """Atomically write status.json with ``fields`` merged into the current status."""
        status = self.read_status() if os.path.lexists(self.status_file) else {}
        status.update(fields)
        atomic_write_text(self.status_file, json.dumps(status, indent=2), overwrite=True)

    def read_config(self) -> Any:
        """The run's resolved config (``config.yaml``) as a :class:`TrainConfig`.

        Raises:
            ConfigError: If the file is a link, not a valid config (located by
                :func:`~frarl.training.config.load_config`), or not a resolved config at all
                (an empty file or one missing :data:`RUN_CONFIG_KEYS`, which every
                config.yaml frarl wrote holds).
        """
        import yaml

        from frarl.training.config import load_config

        path = self.config
        refuse_link(path)
        if not path.is_file():
            raise ConfigError(f"{self.root}: not a frarl run folder (no config.yaml)")
        # located errors; it fills in defaults, hence the check below
        cfg = load_config(path, run_folder=True)
        raw = yaml.safe_load(read_text(path, "a run's config"))
        missing = [key for key in RUN_CONFIG_KEYS if not isinstance(raw, dict) or key not in raw]
        if missing:
            raise ConfigError(
                f"{path}: not a run's resolved config (no {', '.join(missing)}; frarl writes "
                "every field): the file is damaged"
            )
        return cfg

    def mark(self) -> None:
        """Write the marker that lets a later ``--force`` clear this folder."""
        if not os.path.lexists(self.marker):
            atomic_write_text(self.marker, json.dumps({"frarl_run": 1}) + "\n")


class RunBusyError(ConfigError):
    """Another process is training the run (it holds the run folder's lock)."""


class RunLock:
    """An exclusive, process-held lock on a run folder (``flock`` on ``.frarl-lock``).

    The lock file stays in place (only the kernel's lock matters), so a process killed with
    the lock held leaves a file that the next :meth:`acquire` simply locks again. The file
    is rewritten in place with the holder's pid and host, which a refused caller reports;
    this is the one file not written through :mod:`mtlfalsify.atomic`, because replacing it
    would swap the inode the lock lives on.

    Args:
        root: The run folder (it must exist when acquiring).
    """

    def __init__(self, root: str | Path) -> None:
        self.path = Path(root) / LOCK
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        """Take the lock, or raise :class:`RunBusyError` naming the process that holds it.

        The lock file is opened with :func:`open_in_place`: a link planted as
        ``.frarl-lock`` (or a hard link to a file elsewhere) is refused, never truncated.

        Raises:
            RunBusyError: Another process holds the lock.
            RunLinkError: The lock file is a link or not a regular file of one name.
            ConfigError: The lock file cannot be created.
        """
        if self._fd is not None:
            return self
        fd = open_in_place(self.path, os.O_RDWR | os.O_CREAT, what="create the run lock")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            raise RunBusyError(
                f"{self.path.parent}: the run is in use by {holder}; wait for it to finish "
                "(or stop it) and resume then"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        """Release the lock (closing the file releases the ``flock``); safe to call twice."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def create_run_folder(
    root: str | Path, *, force: bool = False, lock: RunLock | None = None
) -> RunFolder:
    """Create a fresh run folder, refusing to overwrite an existing one unless ``force``.

    ``force`` clears an existing folder only if it is empty or a run folder of ours (it holds
    the marker) with nothing in it, at any depth, but what frarl writes (:data:`LAYOUT`;
    :func:`foreign_entries`); then it removes only those files. The folder itself and
    anything of the user's are never deleted, and a symbolic link counts as the user's.

    Args:
        root: The run folder.
        force: Clear an existing run folder of ours.
        lock: Acquired before anything is cleared (and left held), so a run in use by another
            process is never cleared under it.

    Raises:
        ConfigError: If the folder exists and ``force`` is false, or it is not a run folder
            of ours, or it holds entries frarl did not write (named, with their path inside
            the folder); :class:`RunBusyError` if another process holds its lock.
    """
    run = RunFolder(Path(root))
    if run.root.exists():
        if not force:
            raise ConfigError(
                f"{run.root}: run folder exists; pass --force to overwrite it "
                f"or --resume {run.root} to continue it"
            )
        if not run.root.is_dir():
            raise ConfigError(f"{run.root}: exists and is not a folder; refusing to delete it")
        refuse_link(run.marker)
        if any(run.root.iterdir()) and not run.marker.is_file():
            raise ConfigError(
                f"{run.root}: not marked as a frarl run folder (no {MARKER}); refusing to "
                "delete it, remove it yourself or choose another --out"
            )
        strays = foreign_entries(run.root, LAYOUT)
        if strays:
            shown = ", ".join(strays[:5]) + (", ..." if len(strays) > 5 else "")
            raise ConfigError(
                f"{run.root}: holds files frarl did not write ({shown}); "
                "refusing to delete the run, move them out or choose another --out"
            )
    else:
        try:
            run.root.mkdir(parents=True)
        except OSError as exc:
            raise ConfigError(f"{run.root}: cannot create the run folder: {exc.strerror}") from None
    if lock is not None:
        lock.acquire()
    try:
        clear_layout(run.root, LAYOUT, keep=frozenset({LOCK}))
    except OSError as exc:
        raise ConfigError(f"{run.root}: cannot clear the run folder: {exc.strerror}") from None
    run.mark()
    return run


def remove_run(run: RunFolder, *, folder: bool) -> None:
    """Remove what frarl wrote in ``run`` (:data:`LAYOUT`), lock and marker included.

    For a run that failed before training started (nothing in it is worth keeping), so that
    the same ``frarl train`` works again without ``--force``. Files of the user's stay.

    Args:
        run: The run folder.
        folder: Remove the folder too (when it did not exist before), if it is empty then.
    """
    with contextlib.suppress(OSError):
        clear_layout(run.root, LAYOUT)
        if folder:
            os.rmdir(run.root)


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as strict JSON (no NaN/Infinity) atomically, creating parent folders.

    Raises:
        RunLinkError: If ``path`` or its folder is a symbolic link (the file would land
            outside the run folder); the link is left as it is.
    """
    refuse_link(path.parent)
    refuse_link(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False), overwrite=True)
