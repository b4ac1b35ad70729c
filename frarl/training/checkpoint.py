"""Checkpoints: everything a killed run needs to continue from its last saved step.

A checkpoint is a folder ``checkpoints/step_<n>/`` holding

- ``model.zip``: the protagonist (policy weights *and* Adam state, via ``PPO.save``);
- ``adversary.zip``: the RARL adversary (rarl only);
- ``pool.npz``: the FRARL falsified-scenario pool (frarl only);
- ``state.json``: step count, iteration counters, the schedule of evaluations, checkpoints and
  falsification rounds, falsifier round number;
- ``rng.json``: every RNG state (torch's as its uint8 values, numpy's legacy global,
  Python's ``random``, the trainer's numpy Generators' ``bit_generator.state``), restored
  after loading because ``PPO.load`` reseeds;
- ``episodes.npz``: the in-flight episodes (simulator state of every env, the monitor's
  running returns, the agents' last observations and episode buffers), so a resumed run
  continues them exactly (:mod:`frarl.training.episode_state`);
- ``logger.json``: the values the SB3 logger recorded and had not yet written to
  ``progress.csv`` (the last update's ``train/*``, the boundary's ``eval_*``/``falsifier/*``),
  so the first row after a resume is complete (:func:`frarl.training.logs.pending_values`);
- ``manifest.json``: the size and SHA-256 of each file above, written last.

Nothing is pickled: JSON, ``.npz`` read with ``allow_pickle=False``, and SB3 zips read by
:func:`frarl.training.ppo.load_ppo`. A checkpoint is written file by file (each atomically)
into ``step_<n>.tmp``, verified against its manifest and renamed, so a kill while saving
leaves the previous checkpoint intact. On resume :func:`latest_checkpoint` verifies each
checkpoint against its manifest and checks that its files hold what they should (the counters
of ``state.json`` are integers and match the folder's step, ``rng.json`` has the snapshot's
shape, the ``.npz`` files hold plain numeric arrays, the zips' plain entries are usable:
:func:`verify_checkpoint`), newest first, and falls back to the newest good one, saying which
it skipped and why. Checkpoints written before the manifest (format 1, ``rng.pkl``)
still resume: their RNG file is read by :mod:`frarl.training.legacy_rng`, which unpickles
nothing but the numpy/torch constructors of an RNG snapshot.
"""

from __future__ import annotations

import hashlib
import io
import json
import random
import re
import shutil
import sys
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from frarl.training.legacy_rng import read_legacy_rng
from frarl.training.logs import PENDING, pending_values
from frarl.training.run_folder import RunFolder, read_bytes, read_json
from mtlfalsify.atomic import atomic_write_text, write_with
from mtlfalsify.errors import ConfigError, WriteError

if TYPE_CHECKING:
    from frarl.counterexamples import CounterexamplePool

FORMAT = 2
MANIFEST = "manifest.json"


@dataclass
class TrainingState:
    """Counters that place a run on its schedule (saved as ``state.json``).

    Attributes:
        steps: Protagonist environment steps done (SB3 ``num_timesteps``).
        adversary_steps: RARL adversary environment steps done.
        next_eval_step: Step of the next learning-curve evaluation.
        next_checkpoint_step: Step of the next checkpoint.
        falsification_rounds: FRARL falsification rounds done.
        last_boundary_step: Step at which the iteration-boundary hooks last ran (a resumed run
            must not run them twice at its checkpoint step).
        extra: Kept so older checkpoints load: their RARL schedule wrote ``adversary_round``
            here; RARL now resumes from the two models' step counts (:func:`frarl.rarl.learn`).
    """

    steps: int = 0
    adversary_steps: int = 0
    next_eval_step: int = 0
    next_checkpoint_step: int = 0
    falsification_rounds: int = 0
    last_boundary_step: int = -1
    extra: dict[str, Any] = field(default_factory=dict)


def capture_rng(generators: dict[str, np.random.Generator]) -> dict[str, Any]:
    """Snapshot the global RNGs SB3/torch draw from and the named Generators, as plain JSON."""
    name, key, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002 -- SB3 seeds it
    version, internal, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state().tolist(),
        "numpy": {
            "bit_generator": name,
            "key": key.tolist(),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": [version, list(internal), gauss_next],
        "generators": {k: g.bit_generator.state for k, g in generators.items()},
    }


def restore_rng(snapshot: dict[str, Any], generators: dict[str, np.random.Generator]) -> None:
    """Restore a :func:`capture_rng` snapshot (Generators are updated in place).

    Raises:
        ConfigError: If the snapshot does not have the shape :func:`capture_rng` writes.
    """
    try:
        torch.set_rng_state(torch.tensor(snapshot["torch"], dtype=torch.uint8))
        n = snapshot["numpy"]
        key = np.asarray(n["key"], dtype=np.uint32)
        state = (n["bit_generator"], key, n["pos"], n["has_gauss"], n["cached_gaussian"])
        np.random.set_state(state)  # noqa: NPY002 -- see capture_rng
        version, internal, gauss_next = snapshot["python"]
        random.setstate((version, tuple(internal), gauss_next))
        for name, saved in snapshot["generators"].items():
            if name in generators:
                generators[name].bit_generator.state = saved
    except (KeyError, TypeError, ValueError, RuntimeError, OverflowError) as exc:
        raise ConfigError(f"the checkpoint's RNG snapshot (rng.json) is malformed: {exc}") from None


def checkpoint_dir(run: RunFolder, step: int) -> Path:
    """The folder of the checkpoint at ``step``."""
    return run.checkpoints / f"step_{step:09d}"


def _digest(path: Path) -> dict[str, Any]:
    data = path.read_bytes()
    return {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def save_checkpoint(
    run: RunFolder,
    state: TrainingState,
    *,
    model: Any,
    adversary: Any | None,
    pool: CounterexamplePool | None,
    generators: dict[str, np.random.Generator],
    episodes: Mapping[str, np.ndarray],
    keep: int,
) -> Path:
    """Write a verified checkpoint for ``state.steps`` and prune all but the ``keep`` newest.

    Args:
        run: The run folder.
        state: The schedule counters.
        model: The protagonist PPO agent.
        adversary: The RARL adversary PPO agent, or None.
        pool: The FRARL callback's pool, or None.
        generators: The trainer's numpy Generators, saved with the global RNG states.
        episodes: The in-flight episode arrays (:func:`frarl.training.episode_state.capture`).
        keep: How many checkpoints to keep.

    Raises:
        WriteError: If a file cannot be written (full disk, read-only folder) or does not
            read back as written; nothing of the new checkpoint is left behind.
    """
    final = checkpoint_dir(run, state.steps)
    tmp = final.with_suffix(".tmp")
    writers: dict[str, Callable[[Path], object]] = {"model.zip": model.save}
    if adversary is not None:
        writers["adversary.zip"] = adversary.save
    if pool is not None:
        writers["pool.npz"] = pool.save
    writers["episodes.npz"] = lambda path: np.savez(path, **episodes)
    texts = {
        "state.json": json.dumps(state.__dict__, indent=2),
        "rng.json": json.dumps(capture_rng(generators)),
    }
    logger = getattr(model, "_logger", None)  # set by set_logger (the trainer always does)
    if logger is not None:
        texts[PENDING] = json.dumps(pending_values(logger), indent=1)
    try:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for name, writer in writers.items():
            write_with(tmp / name, writer)
        for name, text in texts.items():
            atomic_write_text(tmp / name, text)
        files = {name: _digest(tmp / name) for name in [*writers, *texts]}
        manifest = {"format": FORMAT, "step": state.steps, "files": files}
        atomic_write_text(tmp / MANIFEST, json.dumps(manifest, indent=2))
        problem = verify_checkpoint(tmp)
        if problem is not None:
            raise WriteError(f"checkpoint does not read back as written: {problem}", path=str(tmp))
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise WriteError(
            f"cannot write the checkpoint: {exc.strerror or exc}", path=str(tmp)
        ) from None
    except WriteError:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for old in list_checkpoints(run)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def list_checkpoints(run: RunFolder) -> list[Path]:
    """Completed checkpoint folders, oldest first (not verified; see :func:`verify_checkpoint`)."""
    if not run.checkpoints.is_dir():
        return []
    return sorted(p for p in run.checkpoints.glob("step_*") if p.suffix != ".tmp" and p.is_dir())


def verify_checkpoint(folder: Path) -> str | None:
    """Why the checkpoint in ``folder`` cannot be resumed from, or None if it is good.

    Format 2: every file of the manifest is present with its size and SHA-256. Format 1
    (no manifest): ``model.zip`` passes its zip CRCs, ``state.json`` parses and ``rng.pkl``
    reads through the restricted legacy reader.
    """
    manifest = folder / MANIFEST
    if manifest.is_file():
        try:
            files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
            for name, expected in files.items():
                path = folder / Path(name).name
                if not path.is_file():
                    return f"{name} is missing"
                if _digest(path) != expected:
                    return f"{name} does not match its checksum"
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            return f"{MANIFEST} is unreadable ({type(exc).__name__})"
        return _content_problem(folder)
    for name in ("model.zip", "state.json", "rng.pkl"):
        if not (folder / name).is_file():
            return f"{name} is missing" if any(folder.iterdir()) else "the folder is empty"
    try:
        with zipfile.ZipFile(folder / "model.zip") as archive:
            if archive.testzip() is not None:
                return "model.zip is damaged"
        load_state(folder)
        read_legacy_rng(folder / "rng.pkl")
    except (OSError, EOFError, zipfile.BadZipFile, ConfigError) as exc:
        return f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # any failure of the restricted reader: damaged
        return f"rng.pkl is unreadable ({type(exc).__name__}: {exc})"
    return None


#: The numpy dtype kinds a checkpoint's arrays may have (booleans, integers, floats, and the
#: strings of a legacy pool's ``name``): nothing that needs unpickling.
_PLAIN_KINDS = "biufU"


def _npz_problem(path: Path) -> str | None:
    """Why the ``.npz`` at ``path`` is not plain numeric arrays, or None."""
    try:
        # from bytes: np.load leaves its file open when a damaged zip fails to open
        with np.load(io.BytesIO(read_bytes(path)), allow_pickle=False) as data:
            for key in data.files:
                kind = data[key].dtype.kind
                if kind not in _PLAIN_KINDS:
                    return f"{path.name}: array {key!r} has dtype kind {kind!r}, not numbers"
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            return f"{path.name}: holds an object array (frarl loads no pickles)"
        return f"{path.name}: not an .npz of arrays ({exc})"
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        return f"{path.name}: not an .npz of arrays ({type(exc).__name__}: {exc})"
    return None


def _rng_problem(snapshot: Any) -> str | None:
    """Why ``snapshot`` does not have the shape :func:`capture_rng` writes, or None."""
    if not isinstance(snapshot, dict):
        return "not a JSON object"
    missing = sorted({"torch", "numpy", "python", "generators"} - set(snapshot))
    if missing:
        return f"no {', '.join(missing)}"
    torch_state, n, py = snapshot["torch"], snapshot["numpy"], snapshot["python"]
    if not (
        isinstance(torch_state, list) and all(_is_int(b) and 0 <= b < 256 for b in torch_state)
    ):
        return "'torch' is not a list of bytes"
    if not (isinstance(n, dict) and isinstance(n.get("key"), list)):
        return "'numpy' is not numpy's state"
    if not (isinstance(py, list) and len(py) == 3 and isinstance(py[1], list)):
        return "'python' is not Python's random state"
    if not isinstance(snapshot["generators"], dict):
        return "'generators' is not an object"
    return None


def _content_problem(folder: Path) -> str | None:
    """Why the files of a checkpoint (whose checksums match) cannot be resumed from, or None."""
    from frarl.training.run_policy import check_policy_file

    try:
        state = load_state(folder)
    except ConfigError as exc:
        return f"state.json: {str(exc).split(': ', 1)[-1]}"
    step = re.fullmatch(r"step_([0-9]+)(\.tmp)?", folder.name)
    if step is not None and int(step[1]) != state.steps:
        return f"state.json: steps is {state.steps}, not the checkpoint's step {int(step[1])}"
    rng = folder / "rng.json"
    if rng.is_file():
        try:
            problem = _rng_problem(read_json(rng, "an RNG snapshot"))
        except ConfigError as exc:
            problem = str(exc).split(": ", 1)[-1]
        if problem is not None:
            return f"rng.json: {problem}"
    for name in ("pool.npz", "episodes.npz"):
        if (folder / name).is_file() and (problem := _npz_problem(folder / name)) is not None:
            return problem
    pending = folder / PENDING
    if pending.is_file():
        from frarl.training.logs import restore_pending

        try:
            restore_pending(_Sink(), pending)
        except ConfigError as exc:
            return f"{PENDING}: {str(exc).split(': ', 1)[-1]}"
    for name in ("model.zip", "adversary.zip"):
        if (folder / name).is_file():
            try:
                check_policy_file(folder / name)
            except ConfigError as exc:
                return f"{name}: {str(exc).split(': ', 1)[-1]}"
    return None


class _Sink:
    """Where :func:`_content_problem` restores a logger's pending values to check them."""

    def __init__(self) -> None:
        self.name_to_value: dict[str, Any] = {}
        self.name_to_excluded: dict[str, Any] = {}
        self.name_to_count: dict[str, int] = {}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def latest_checkpoint(run: RunFolder, *, say: Callable[[str], object] | None = None) -> Path:
    """The newest checkpoint that verifies, skipping (and reporting) damaged newer ones.

    Args:
        run: The run folder.
        say: Where to report each skipped checkpoint (default: stderr).

    Raises:
        ConfigError: If the run has no good checkpoint (killed before the first one, or all
            damaged).
    """
    say = say or (lambda line: print(line, file=sys.stderr))
    found = list_checkpoints(run)
    skipped = []
    for folder in reversed(found):
        problem = verify_checkpoint(folder)
        if problem is None:
            for bad, why in skipped:
                say(f"frarl: skipping damaged checkpoint {bad} ({why}); using {folder.name}")
            return folder
        skipped.append((folder.name, problem))
    if skipped:
        details = "; ".join(f"{name}: {why}" for name, why in skipped)
        raise ConfigError(
            f"{run.root}: no usable checkpoint ({details}); start it again with --force"
        )
    raise ConfigError(
        f"{run.root}: no checkpoint to resume from (killed before the first one); "
        "start it again with --force"
    )


#: The counters of ``state.json`` and their least value (``last_boundary_step``: -1, none yet).
_COUNTERS = {
    "steps": 0,
    "adversary_steps": 0,
    "next_eval_step": 0,
    "next_checkpoint_step": 0,
    "falsification_rounds": 0,
    "last_boundary_step": -1,
}


def load_state(folder: Path) -> TrainingState:
    """Read ``state.json`` of a checkpoint.

    Raises:
        ConfigError: If it is not the JSON object of a :class:`TrainingState` (every counter
            an integer, at least 0; ``extra`` an object), naming the file and the key.
    """
    path = folder / "state.json"
    data = read_json(path, "a training state")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a training state: a JSON object is expected")
    unknown = sorted(set(data) - set(_COUNTERS) - {"extra"})
    if unknown:
        raise ConfigError(f"{path}: not a training state: unknown key {unknown[0]!r}")
    for key, least in _COUNTERS.items():
        if key in data and not (_is_int(data[key]) and data[key] >= least):
            raise ConfigError(f"{path}: {key} must be an integer >= {least}, got {data[key]!r}")
    if not isinstance(data.get("extra", {}), dict):
        raise ConfigError(f"{path}: extra must be an object, got {data['extra']!r}")
    return TrainingState(**data)


def load_rng(folder: Path) -> dict[str, Any]:
    """Read the RNG snapshot of a checkpoint: ``rng.json``, or a format-1 ``rng.pkl``.

    Raises:
        ConfigError: If the file is unreadable, not the shape :func:`capture_rng` writes, or
            (``rng.pkl``) names a global it may not.
    """
    path = folder / "rng.json"
    if path.is_file():
        snapshot = read_json(path, "an RNG snapshot")
        problem = _rng_problem(snapshot)
        if problem is not None:
            raise ConfigError(f"{path}: not an RNG snapshot: {problem}")
        return snapshot
    path = folder / "rng.pkl"
    try:
        return read_legacy_rng(path)
    except Exception as exc:  # a restricted unpickler may raise anything
        raise ConfigError(f"{path}: cannot read the RNG snapshot: {exc}") from None


def load_episodes(folder: Path) -> dict[str, np.ndarray] | None:
    """The in-flight episode arrays of a checkpoint, or None (format 1 has none)."""
    path = folder / "episodes.npz"
    if not path.is_file():
        return None
    try:
        with np.load(io.BytesIO(read_bytes(path)), allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{path}: cannot read the episode state: {exc}") from None
