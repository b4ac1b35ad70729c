"""The HighD loader and the paper's preprocessing (section "Dataset").

HighD (Krajewski et al., ITSC 2018; licensed, so users point this at their own copy) stores
each recording ``XX`` as three CSV files in one folder:

- ``XX_recordingMeta.csv``: one row; ``frameRate`` (25).
- ``XX_tracksMeta.csv``: one row per track; ``id``, ``width`` (the vehicle *length*: the
  bounding box is axis-aligned with the road), ``numFrames``, ``class``,
  ``drivingDirection`` (1 = towards -x, the upper lanes; 2 = towards +x),
  ``numLaneChanges``.
- ``XX_tracks.csv``: one row per track and frame; ``frame``, ``id``, ``x`` (upper-left corner
  of the bounding box), ``width``, ``xVelocity``, ``xAcceleration``, ``laneId``, ...; velocities
  and accelerations are along +x, so they are negative for drivingDirection 1.

Pipeline (as the paper): drop lane-changing tracks (``numLaneChanges > 0``), keep tracks with
at least 250 frames, take the longitudinal acceleration of the first 250 frames
(``xAcceleration`` times -1 for drivingDirection 1) and append its time-reversed copy, giving
500 steps; the initial leader velocity is the longitudinal speed at the first frame. Only
velocity and acceleration are used: the leader's position comes from the start rule of the
environment (``s_safe + U[0, 40]``), so ``x`` and the length are not needed (the length is
kept as metadata). The full dataset gives the paper's 93,454 scenarios; split them with
:func:`highd_split` (70/30, seeded). Parsed recordings are cached like the synthetic data.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from frarl.car_following.scenarios.base import ScenarioSet
from frarl.car_following.scenarios.synthetic import cache_root
from mtlfalsify.errors import ConfigError

FRAME_RATE = 25
_TRACK_COLUMNS = ("frame", "id", "xVelocity", "xAcceleration")
_META_COLUMNS = ("id", "width", "numFrames", "class", "drivingDirection", "numLaneChanges")
_RECORDING = re.compile(r"^(\d+)_recordingMeta\.csv$")


def _read(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise ConfigError(f"{path}: missing HighD file")
    header = pd.read_csv(path, nrows=0).columns
    missing = [c for c in columns if c not in header]
    if missing:
        raise ConfigError(f"{path}: missing HighD columns {missing}")
    return pd.read_csv(path, usecols=list(columns))


def load_recording(folder: Path, rec: str, *, min_frames: int = 250, cut: int = 250) -> ScenarioSet:
    """Apply the pipeline to recording ``rec`` (e.g. ``"01"``) of a HighD folder.

    Raises:
        ConfigError: On missing files or columns, a frame rate other than 25 Hz, or a track
            whose frames are not consecutive.
    """
    meta = _read(folder / f"{rec}_recordingMeta.csv", ("id", "frameRate"))
    rate = float(meta["frameRate"].iloc[0])
    if rate != FRAME_RATE:
        raise ConfigError(f"{folder}/{rec}_recordingMeta.csv: frameRate {rate}, expected 25")
    tracks_meta = _read(folder / f"{rec}_tracksMeta.csv", _META_COLUMNS)
    keep = tracks_meta[
        (tracks_meta["numLaneChanges"] == 0) & (tracks_meta["numFrames"] >= min_frames)
    ].sort_values("id")
    tracks = _read(folder / f"{rec}_tracks.csv", _TRACK_COLUMNS)
    tracks = tracks[tracks["id"].isin(keep["id"])].sort_values(["id", "frame"], kind="stable")
    ids = tracks["id"].to_numpy()
    wanted = keep["id"].to_numpy()
    starts = np.searchsorted(ids, wanted)
    counts = np.searchsorted(ids, wanted, side="right") - starts
    short = counts < cut
    if short.any():
        raise ConfigError(
            f"{folder}/{rec}_tracks.csv: track {wanted[short][0]} has {counts[short][0]} rows, "
            f"fewer than its numFrames in tracksMeta"
        )
    rows = starts[:, None] + np.arange(cut)[None, :]
    frames = tracks["frame"].to_numpy()[rows]
    gaps = np.flatnonzero((np.diff(frames, axis=1) != 1).any(axis=1))
    if gaps.size:
        raise ConfigError(f"{folder}/{rec}_tracks.csv: frames of track {wanted[gaps[0]]} skip")
    sign = np.where(keep["drivingDirection"].to_numpy() == 1, -1.0, 1.0)
    accel = sign[:, None] * tracks["xAcceleration"].to_numpy(dtype=np.float64)[rows]
    v_lead0 = sign * tracks["xVelocity"].to_numpy(dtype=np.float64)[starts]
    if (v_lead0 < 0).any():
        bad = wanted[np.flatnonzero(v_lead0 < 0)[0]]
        raise ConfigError(f"{folder}/{rec}: track {bad} drives against its drivingDirection")
    return ScenarioSet(
        np.concatenate([accel, accel[:, ::-1]], axis=1).astype(np.float32),
        v_lead0,
        meta={
            "recording": np.full(len(wanted), int(rec)),
            "track": wanted,
            "length": keep["width"].to_numpy(dtype=np.float64),
            "truck": keep["class"].astype(str).str.lower().eq("truck").to_numpy(),
        },
        name="highd",
    )


def recordings(folder: str | Path) -> list[str]:
    """The recording ids (``"01"``, ...) of a HighD folder, sorted."""
    path = Path(folder)
    if not path.is_dir():
        raise ConfigError(f"{path}: not a folder (point it at HighD's data/ folder)")
    found = sorted(m.group(1) for f in path.iterdir() if (m := _RECORDING.match(f.name)))
    if not found:
        raise ConfigError(f"{path}: no XX_recordingMeta.csv files (is this HighD's data/ folder?)")
    return found


def load_highd(
    folder: str | Path,
    *,
    min_frames: int = 250,
    cut: int = 250,
    cache: bool = True,
) -> ScenarioSet:
    """All recordings of a HighD folder through the paper's pipeline, as one ScenarioSet.

    Args:
        folder: HighD's ``data/`` folder (with ``XX_tracks.csv`` etc.).
        min_frames: Minimum track length in frames (250).
        cut: Frames kept per track before the reversed copy is appended (250 -> 500 steps).
        cache: Cache the result under ``$FRARL_CACHE`` (keyed by the files' sizes and times).
    """
    if cut > min_frames:
        raise ConfigError(f"cut ({cut}) must not exceed min_frames ({min_frames})")
    path = Path(folder).resolve()
    recs = recordings(path)
    target = None
    if cache:
        stamp = [
            (f.name, f.stat().st_size, f.stat().st_mtime_ns) for f in sorted(path.glob("*.csv"))
        ]
        blob = json.dumps([str(path), stamp, min_frames, cut, 1])
        target = cache_root() / f"highd-{hashlib.sha256(blob.encode()).hexdigest()[:16]}.npz"
        if target.is_file():
            return ScenarioSet.load(target)
    parts = [load_recording(path, r, min_frames=min_frames, cut=cut) for r in recs]
    result = ScenarioSet.concatenate(parts, name="highd")
    if target is not None:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(f".{id(result)}.tmp.npz")
        result.save(tmp)
        tmp.replace(target)
    return result


def highd_split(
    folder: str | Path,
    split: str,
    *,
    seed: int = 0,
    train_fraction: float = 0.7,
    cache: bool = True,
) -> ScenarioSet:
    """The ``"train"`` or ``"test"`` split of :func:`load_highd` (floor(0.7 N) train rows)."""
    if split not in ("train", "test"):
        raise ConfigError(f"unknown split '{split}' (known: train, test)")
    train, test = load_highd(folder, cache=cache).split(train_fraction, seed)
    return train if split == "train" else test
