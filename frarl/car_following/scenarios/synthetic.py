"""Synthetic naturalistic lead-vehicle scenarios: the built-in default (HighD is licensed).

The model (:class:`NaturalisticModel`), per trajectory, vectorised over all trajectories:

1. Vehicle class: a truck with probability ``truck_share`` (0.18; HighD recording 01 holds
   863 cars and 184 trucks, 17.6 % trucks -- its recordingMeta file, Krajewski et al. 2018).
2. Desired speed v_des ~ N(33, 4.5) m/s for cars (about 119 km/h, below the German Autobahn
   advisory speed of 130 km/h that free-flowing HighD car traffic clusters around) and
   N(24, 1.5) m/s for trucks (about 86 km/h: the legal limit is 80 km/h, StVO section 3(3),
   and HighD trucks drive slightly above it), clipped to ``speed_limits``. The trajectory
   starts at v_des.
3. Acceleration a_k = x_k - k_v (v_k - v_des) + b_k, clipped to [-a_max, accel_upper]:
   x is an Ornstein-Uhlenbeck process (time constant ``accel_time_constant`` = 2 s) passed
   through a first-order lag (``jerk_time_constant`` = 0.5 s) and scaled to the stationary
   std ``accel_std`` = 0.3 m/s^2, so accelerations are smooth (jerk std about 0.3 m/s^3,
   where a bare OU process would have white-noise jerk of about 1.5 m/s^3 at 25 Hz);
   -k_v (v - v_des) with k_v = 0.1 1/s pulls the speed back to the desired one. Lane-following
   highway accelerations are small (here 95 % of the samples outside braking events lie
   within +-0.5 m/s^2), and harsh ones are rare at highway speeds (the SHRP2 naturalistic
   study, Ali, "Characterizing Human Driving Behavior Through an Analysis of Naturalistic
   Driving Data", Virginia Tech 2022: longitudinal acceleration epochs become rarer with
   the roadway speed category, harsh ones by orders of magnitude).
4. Hard braking: with probability ``brake_probability`` per trajectory (0.05), one
   trapezoidal braking pulse b starts at U[1, 15] s: it ramps to a peak deceleration
   U[3, 8] m/s^2 at a jerk of 10 m/s^3, holds it U[0.5, 2.5] s and ramps back. Real hard
   braking (beyond 0.3 g = 2.9 m/s^2) is far rarer on highways; this share is an enrichment
   so that the training data contain critical situations, and it is a parameter.

The default dataset has the paper's size, 93,454 trajectories of 500 steps, split 70/30
(65,417 / 28,037) with a seed, and is cached on disk (``$FRARL_CACHE`` or
``~/.cache/frarl``) as ``.npy`` files keyed by a hash of every generator parameter; the
acceleration arrays are memory-mapped, so many env processes share one copy.

>>> s = generate_naturalistic(8, seed=3)
>>> s.lead_accel.shape, s.lead_accel.dtype.name
((8, 500), 'float32')
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError

#: The paper's dataset size (HighD lane-following tracks with at least 250 frames).
PAPER_SIZE = 93_454
_FORMAT_VERSION = 1
_SPLITS = ("train", "test")


@dataclass(frozen=True)
class NaturalisticModel:
    """Parameters of the synthetic lead-vehicle model (see the module docstring)."""

    truck_share: float = 0.18
    car_speed: tuple[float, float] = (33.0, 4.5)
    truck_speed: tuple[float, float] = (24.0, 1.5)
    speed_limits: tuple[float, float] = (15.0, 45.0)
    accel_std: float = 0.3
    accel_time_constant: float = 2.0
    jerk_time_constant: float = 0.5
    speed_gain: float = 0.1
    accel_upper: float = 2.5
    a_max: float = 10.0
    brake_probability: float = 0.05
    brake_start: tuple[float, float] = (1.0, 15.0)
    brake_peak: tuple[float, float] = (3.0, 8.0)
    brake_hold: tuple[float, float] = (0.5, 2.5)
    brake_jerk: float = 10.0
    length: int = 500
    dt: float = 0.04

    def __post_init__(self) -> None:
        """Reject parameters outside their meaning."""
        if not (0 <= self.truck_share <= 1 and 0 <= self.brake_probability <= 1):
            raise ConfigError("truck_share and brake_probability must be in [0, 1]")
        if (
            min(
                self.accel_std,
                self.accel_time_constant,
                self.jerk_time_constant,
                self.brake_jerk,
                self.dt,
            )
            <= 0
        ):
            raise ConfigError("accel_std, time constants, brake_jerk and dt must be > 0")
        if self.length < 1 or self.speed_limits[0] < 0:
            raise ConfigError("length must be >= 1 and speeds >= 0")


def generate_naturalistic(
    n: int, seed: int = 0, model: NaturalisticModel = NaturalisticModel()
) -> ScenarioSet:
    """Generate ``n`` trajectories of the model, deterministically from ``seed``.

    Returns:
        A :class:`ScenarioSet` (float32 accelerations, sampled initial gaps, ego starting at
        the leader's speed) with metadata ``truck`` and ``brake_event`` (bool per trajectory).
    """
    m = model
    rng = np.random.default_rng(seed)
    truck = rng.random(n) < m.truck_share
    mean = np.where(truck, m.truck_speed[0], m.car_speed[0])
    std = np.where(truck, m.truck_speed[1], m.car_speed[1])
    v_des = np.clip(mean + std * rng.standard_normal(n), *m.speed_limits)
    event = rng.random(n) < m.brake_probability
    start = rng.uniform(*m.brake_start, size=n)
    peak = np.where(event, rng.uniform(*m.brake_peak, size=n), 0.0)
    ramp = np.maximum(peak, 1e-9) / m.brake_jerk
    end = start + 2.0 * ramp + rng.uniform(*m.brake_hold, size=n)
    phi = np.exp(-m.dt / m.accel_time_constant)
    psi = np.exp(-m.dt / m.jerk_time_constant)
    # y: unit-variance AR(1) (the exact OU discretisation); x: y through the lag, whose
    # stationary variance is (1 - psi)^2 (1 + phi psi) / ((1 - psi^2)(1 - phi psi)).
    lag_var = (1 - psi) ** 2 * (1 + phi * psi) / ((1 - psi * psi) * (1 - phi * psi))
    gain = m.accel_std / np.sqrt(lag_var)
    y = rng.standard_normal(n)
    x = np.sqrt(lag_var) * rng.standard_normal(n)
    v = v_des.copy()
    out = np.empty((n, m.length), dtype=np.float32)
    for k in range(m.length):
        t = k * m.dt
        # Trapezoid: rises at jerk brake_jerk from start, falls symmetrically before end.
        pulse = -peak * np.clip(np.minimum((t - start) / ramp, (end - t) / ramp), 0.0, 1.0)
        a = np.clip(gain * x - m.speed_gain * (v - v_des) + pulse, -m.a_max, m.accel_upper)
        out[:, k] = a
        v = np.maximum(v + a * m.dt, 0.0)
        x = psi * x + (1.0 - psi) * y
        y = phi * y + np.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    return ScenarioSet(out, v_des, meta={"truck": truck, "brake_event": event}, name="naturalistic")


def cache_root() -> Path:
    """The cache folder: ``$FRARL_CACHE`` if set, else ``~/.cache/frarl``."""
    return Path(os.environ.get("FRARL_CACHE", "~/.cache/frarl")).expanduser()


def _cache_key(n: int, seed: int, train_fraction: float, model: NaturalisticModel) -> str:
    blob = json.dumps(
        {
            "version": _FORMAT_VERSION,
            "n": n,
            "seed": seed,
            "train_fraction": train_fraction,
            "model": dataclasses.asdict(model),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def naturalistic_split(
    split: str = "train",
    *,
    n: int = PAPER_SIZE,
    seed: int = 0,
    train_fraction: float = 0.7,
    model: NaturalisticModel = NaturalisticModel(),
    cache: bool = True,
) -> ScenarioSet:
    """The train or test split of the default synthetic dataset, generated once and cached.

    Args:
        split: ``"train"`` (70 %) or ``"test"`` (30 %; 28,037 scenarios at the default size).
        n: Number of trajectories before the split.
        seed: Seed of both the generator and the split permutation.
        train_fraction: Share of the training split.
        model: Generator parameters (part of the cache key).
        cache: Read/write the on-disk cache; False regenerates in memory.

    Raises:
        ConfigError: On an unknown split name.
    """
    if split not in _SPLITS:
        raise ConfigError(f"unknown split '{split}' (known: {', '.join(_SPLITS)})")
    if not cache:
        train, test = _generate_split(n, seed, train_fraction, model)
        return train if split == "train" else test
    folder = cache_root() / f"naturalistic-{_cache_key(n, seed, train_fraction, model)}"
    if not (folder / "done").is_file():
        _write_cache(folder, _generate_split(n, seed, train_fraction, model), model, n, seed)
    accel = np.load(folder / f"{split}_lead_accel.npy", mmap_mode="r")
    v_lead0 = np.load(folder / f"{split}_v_lead0.npy")
    meta = {k: np.load(folder / f"{split}_{k}.npy") for k in ("truck", "brake_event")}
    return ScenarioSet(accel, v_lead0, meta=meta, name=f"naturalistic/{split}")


def _generate_split(
    n: int, seed: int, train_fraction: float, model: NaturalisticModel
) -> tuple[ScenarioSet, ScenarioSet]:
    return generate_naturalistic(n, seed, model).split(train_fraction, seed)


def _write_cache(
    folder: Path,
    parts: tuple[ScenarioSet, ScenarioSet],
    model: NaturalisticModel,
    n: int,
    seed: int,
) -> None:
    """Write into a temporary sibling folder, then rename it into place (atomic for readers)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=folder.name + ".", dir=folder.parent))
    for name, part in zip(_SPLITS, parts, strict=True):
        np.save(tmp / f"{name}_lead_accel.npy", np.asarray(part.lead_accel, dtype=np.float32))
        np.save(tmp / f"{name}_v_lead0.npy", part.v_lead0)
        for key in ("truck", "brake_event"):
            np.save(tmp / f"{name}_{key}.npy", part.meta[key])
    params = {"n": n, "seed": seed, "model": dataclasses.asdict(model)}
    (tmp / "params.json").write_text(json.dumps(params, indent=2))
    (tmp / "done").write_text("")
    try:
        tmp.rename(folder)
    except OSError:  # another process finished first: its copy is identical
        shutil.rmtree(tmp, ignore_errors=True)
