"""The per-sample update's fast path in C, compiled on first use (where a C compiler is).

A Python function cannot call the compiled step for less than the cost of a Python call with
keywords plus numba's wrapper (which builds an argument tuple); on a short formula that is
most of a sample's cost, and mstlo's Rust ``update`` is cheaper. ``native_update.c`` (next
to this file) is a vectorcall object: it reads the keywords without building a dict, writes
float and ``np.float64`` values into the engine's slots, calls the numba-compiled
:func:`mtlfalsify.online.stepper._native_step` through its C address, and builds or reuses
the steady-state verdict; anything else goes to the Python update it stands for (its
``before``: the same semantics, the checked paths) or to the monitor's handling of the
step's other answers (``after``).

The module is compiled once per source, Python and platform by the C compiler Python was
built with (``sysconfig``'s ``CC``), into ``MTLFALSIFY_CACHE_DIR`` (default
``~/.cache/mtlfalsify``), written atomically (a temporary name, then a rename), and loaded
from there. Where no compiler is, or it fails, the monitor keeps the Python update: same
verdicts, slower. ``MTLFALSIFY_NATIVE=off`` forces the Python update, ``on`` requires the
C one (a :class:`~mtlfalsify.errors.ConfigError` where it cannot be built).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import os
import shlex
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from types import ModuleType

from mtlfalsify.errors import ConfigError
from mtlfalsify.machine import forced

NATIVE_VARIABLE = "MTLFALSIFY_NATIVE"
CACHE_VARIABLE = "MTLFALSIFY_CACHE_DIR"
MODULE_NAME = "mtlfalsify_native_update"
SOURCE = Path(__file__).with_name("native_update.c")


def cache_dir() -> Path:
    """Where the compiled module goes: ``MTLFALSIFY_CACHE_DIR``, else ``~/.cache/mtlfalsify``."""
    given = os.environ.get(CACHE_VARIABLE, "").strip()
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return Path(base) / "mtlfalsify"


def _library_path(source: bytes) -> Path:
    """The compiled module's path for ``source`` on this Python and platform."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    key = hashlib.sha256(source + sys.version.encode() + suffix.encode()).hexdigest()[:16]
    return cache_dir() / f"native_update_{key}{suffix}"


def _compile(source_path: Path, target: Path) -> None:
    """Compile ``source_path`` into the extension module ``target`` (atomically).

    Raises:
        OSError: No compiler, or it failed (its output in the message).
    """
    compiler = shlex.split(sysconfig.get_config_var("CC") or "cc")
    include = sysconfig.get_paths()["include"]
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, suffix=".so.tmp")
    os.close(handle)
    command = [
        *compiler,
        "-shared",
        "-fPIC",
        "-O2",
        f"-I{include}",
        str(source_path),
        "-o",
        temporary,
    ]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=120)
        if done.returncode:
            raise OSError(f"{shlex.join(command)} failed: {done.stderr.strip()[-2000:]}")
        os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def _load(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # (not an extension module's name)
        raise ImportError(f"{path}: not loadable as an extension module")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@functools.cache
def native_module() -> ModuleType | None:
    """The compiled C module (compiled on first use), or None where it is off or cannot be.

    Raises:
        ConfigError: ``MTLFALSIFY_NATIVE=on`` and it cannot be built or loaded (or the
            variable holds another value than ``auto``, ``on`` or ``off``).
    """
    side = forced(NATIVE_VARIABLE, ("on", "off"))
    if side == "off":
        return None
    try:
        source = SOURCE.read_bytes()
        path = _library_path(source)
        if not path.exists():
            _compile(SOURCE, path)
        return _load(path)
    except (OSError, ImportError, subprocess.SubprocessError) as error:
        if side == "on":
            raise ConfigError(
                f"environment variable {NATIVE_VARIABLE}=on: the C update cannot be built "
                f"or loaded: {error}"
            ) from error
        return None
