"""Scenarios (what the leading vehicle does) stored as arrays, and sources that draw them.

A scenario is the leader's initial gap and velocity, the ego's initial velocity and the
leader's acceleration sequence at 25 Hz (paper, section "Environment": "the acceleration and
initial velocity of the leading vehicle are either extracted from the selected HighD
trajectories, or computed by utilizing the adversaries"). A :class:`ScenarioSet` holds N of
them as arrays; anything with ``sample(n, rng) -> ScenarioSet`` is a :class:`ScenarioSource`
(a set samples itself uniformly; :class:`MixtureSource` mixes sources with weights).

Conventions: a NaN initial gap means "sample in [s_safe, s_safe + 40] at reset"; the ego's
initial velocity defaults to the leader's (the pair starts in equilibrium following, which
the paper leaves open), so eq. (12) gives s_safe = 0.3 v at the start.

>>> import numpy as np
>>> s = ScenarioSet(np.zeros((4, 500)), v_lead0=[20.0, 25.0, 30.0, 35.0])
>>> len(s), s[1].v_ego0, np.isnan(s.gap0).all()
(4, 25.0, np.True_)
>>> train, test = s.split(0.5, seed=0)
>>> len(train), len(test)
(2, 2)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, overload, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, CarFollowingParams, place_leader
from mtlfalsify.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """One scenario.

    Attributes:
        lead_accel: Leader accelerations, shape (L,), m/s^2 at 25 Hz (step i applies entry i).
        v_lead0: Initial leader velocity, m/s (>= 0).
        gap0: Initial bumper-to-bumper gap, m; NaN = sample at reset.
        v_ego0: Initial ego velocity, m/s.
    """

    lead_accel: FloatArray
    v_lead0: float
    gap0: float = math.nan
    v_ego0: float = math.nan
    meta: Mapping[str, object] = field(default_factory=dict)


class ScenarioSet:
    """N scenarios as arrays (rows share the sequence length L).

    Args:
        lead_accel: Leader accelerations (N, L); any float dtype (float32 memmaps stay
            memmaps, nothing is copied).
        v_lead0: Initial leader velocities (N,), m/s, >= 0.
        gap0: Initial gaps (N,) or None; NaN entries (and None) mean "sample at reset".
        v_ego0: Initial ego velocities (N,) or None (= v_lead0).
        meta: Optional per-scenario metadata, name -> (N,) array (e.g. HighD track ids),
            carried through indexing.
        name: Label used in reports.

    Raises:
        ConfigError: On mismatched shapes, non-finite values or negative leader velocities.
    """

    def __init__(
        self,
        lead_accel: ArrayLike,
        v_lead0: ArrayLike,
        gap0: ArrayLike | None = None,
        v_ego0: ArrayLike | None = None,
        *,
        meta: Mapping[str, ArrayLike] | None = None,
        name: str = "scenarios",
    ) -> None:
        acc = lead_accel if isinstance(lead_accel, np.ndarray) else np.asarray(lead_accel, float)
        if acc.ndim != 2 or acc.shape[1] < 1:
            raise ConfigError(f"{name}: lead_accel must have shape (N, L >= 1), got {acc.shape}")
        n = acc.shape[0]
        v_lead = np.asarray(v_lead0, dtype=np.float64).reshape(-1)
        gap = np.full(n, np.nan) if gap0 is None else np.asarray(gap0, dtype=np.float64).reshape(-1)
        v_ego = (
            v_lead.copy() if v_ego0 is None else np.asarray(v_ego0, dtype=np.float64).reshape(-1)
        )
        for label, arr in (("v_lead0", v_lead), ("gap0", gap), ("v_ego0", v_ego)):
            if arr.shape != (n,):
                raise ConfigError(f"{name}: {label} must have shape ({n},), got {arr.shape}")
        v_ego = np.where(np.isnan(v_ego), v_lead, v_ego)  # NaN ego velocity = the leader's
        if not (np.isfinite(v_lead).all() and np.isfinite(v_ego).all()):
            raise ConfigError(f"{name}: initial velocities must be finite")
        if (v_lead < 0).any() or (v_ego < 0).any():
            raise ConfigError(f"{name}: initial velocities must be >= 0")
        if np.isinf(gap).any():
            raise ConfigError(f"{name}: initial gaps must be finite or NaN (= sample)")
        self.lead_accel = acc
        self.v_lead0 = v_lead
        self.gap0 = gap
        self.v_ego0 = v_ego
        self.meta = {k: np.asarray(v).reshape(-1) for k, v in (meta or {}).items()}
        for key, values in self.meta.items():
            if values.shape != (n,):
                raise ConfigError(f"{name}: meta '{key}' must have shape ({n},)")
        self.name = name

    def __len__(self) -> int:
        return int(self.lead_accel.shape[0])

    def __repr__(self) -> str:
        return f"ScenarioSet({self.name!r}, N={len(self)}, L={self.length})"

    @property
    def length(self) -> int:
        """Sequence length L (steps)."""
        return int(self.lead_accel.shape[1])

    @overload
    def __getitem__(self, index: int | np.integer) -> Scenario: ...

    @overload
    def __getitem__(self, index: slice | ArrayLike) -> ScenarioSet: ...

    def __getitem__(self, index: int | slice | ArrayLike) -> Scenario | ScenarioSet:
        """An int gives a :class:`Scenario`; a slice, index array or mask a :class:`ScenarioSet`."""
        if isinstance(index, (int, np.integer)):
            i = int(index)
            return Scenario(
                np.asarray(self.lead_accel[i], dtype=np.float64),
                float(self.v_lead0[i]),
                float(self.gap0[i]),
                float(self.v_ego0[i]),
                {k: v[i] for k, v in self.meta.items()},
            )
        sel = index if isinstance(index, slice) else np.asarray(index)
        return ScenarioSet(
            self.lead_accel[sel],
            self.v_lead0[sel],
            self.gap0[sel],
            self.v_ego0[sel],
            meta={k: v[sel] for k, v in self.meta.items()},
            name=self.name,
        )

    @classmethod
    def from_scenarios(cls, scenarios: Sequence[Scenario], name: str = "scenarios") -> ScenarioSet:
        """Stack single scenarios (all with the same length) into a set."""
        if not scenarios:
            raise ConfigError("from_scenarios needs at least one scenario")
        return cls(
            np.stack([np.asarray(s.lead_accel, dtype=np.float64) for s in scenarios]),
            [s.v_lead0 for s in scenarios],
            [s.gap0 for s in scenarios],
            [s.v_ego0 for s in scenarios],
            name=name,
        )

    @classmethod
    def concatenate(cls, sets: Sequence[ScenarioSet], name: str | None = None) -> ScenarioSet:
        """Join sets of equal length L; metadata keys present in every set are kept."""
        if not sets:
            raise ConfigError("concatenate needs at least one ScenarioSet")
        lengths = {s.length for s in sets}
        if len(lengths) > 1:
            raise ConfigError(f"cannot concatenate scenario sets of lengths {sorted(lengths)}")
        keys = set.intersection(*(set(s.meta) for s in sets))
        return cls(
            np.concatenate([s.lead_accel for s in sets]),
            np.concatenate([s.v_lead0 for s in sets]),
            np.concatenate([s.gap0 for s in sets]),
            np.concatenate([s.v_ego0 for s in sets]),
            meta={k: np.concatenate([s.meta[k] for s in sets]) for k in sorted(keys)},
            name=name or sets[0].name,
        )

    def split(self, train_fraction: float = 0.7, seed: int = 0) -> tuple[ScenarioSet, ScenarioSet]:
        """Random train/test split (the paper's 70/30): ``floor(N * train_fraction)`` train rows.

        With N = 93,454 and 0.7 this gives 65,417 / 28,037, the paper's test-set size.
        Rows are permuted with ``np.random.default_rng(seed)``.
        """
        if not 0.0 < train_fraction < 1.0:
            raise ConfigError(f"train_fraction must be in (0, 1), got {train_fraction}")
        n_train = split_size(len(self), train_fraction)
        order = np.random.default_rng(seed).permutation(len(self))
        train, test = self[np.sort(order[:n_train])], self[np.sort(order[n_train:])]
        train.name, test.name = f"{self.name}/train", f"{self.name}/test"
        return train, test

    def fix_gaps(self, seed: int = 0, params: CarFollowingParams = DEFAULT_PARAMS) -> ScenarioSet:
        """A copy whose open (NaN) initial gaps are drawn now, by the start rule, from ``seed``.

        Useful before evaluating a set in chunks: each chunk then meets the same gaps as a
        single whole-set rollout would, instead of every chunk re-drawing from one seed.
        """
        rng = np.random.default_rng(seed)
        gap = place_leader(self.gap0, self.v_ego0, self.v_lead0, params, rng)
        return ScenarioSet(
            self.lead_accel, self.v_lead0, gap, self.v_ego0, meta=self.meta, name=self.name
        )

    def sample(self, n: int, rng: np.random.Generator) -> ScenarioSet:
        """Draw ``n`` scenarios uniformly with replacement (the ScenarioSource protocol)."""
        return self[rng.integers(0, len(self), size=n)]

    def save(self, path: str | Path) -> None:
        """Write the set to an ``.npz`` file (read back with :meth:`load`)."""
        arrays = {f"meta__{k}": v for k, v in self.meta.items()}
        np.savez(
            path,
            lead_accel=np.asarray(self.lead_accel),
            v_lead0=self.v_lead0,
            gap0=self.gap0,
            v_ego0=self.v_ego0,
            name=np.array(self.name),
            **arrays,
        )

    @classmethod
    def load(cls, path: str | Path) -> ScenarioSet:
        """Read a set written by :meth:`save`."""
        with np.load(path) as data:
            meta = {k.removeprefix("meta__"): data[k] for k in data.files if k.startswith("meta__")}
            return cls(
                data["lead_accel"],
                data["v_lead0"],
                data["gap0"],
                data["v_ego0"],
                meta=meta,
                name=str(data["name"]),
            )


def split_size(n: int, train_fraction: float) -> int:
    """``floor(n * train_fraction)``, robust to the float error of products like 93454 * 0.7."""
    return math.floor(n * train_fraction + 1e-9)


@runtime_checkable
class ScenarioSource(Protocol):
    """Anything that draws a batch of scenarios: ``sample(n, rng) -> ScenarioSet``."""

    def sample(self, n: int, rng: np.random.Generator) -> ScenarioSet:
        """Return ``n`` scenarios drawn with ``rng``."""
        ...


class MixtureSource:
    """Draws each scenario from source i with probability ``weights[i] / sum(weights)``.

    Used to mix a naturalistic training split with a pool of adversarial (falsified)
    scenarios, e.g. ``MixtureSource([train, pool], [0.8, 0.2])``. All sources must produce
    sequences of the same length.

    Args:
        sources: The sources.
        weights: Non-negative weights, not all zero.
    """

    def __init__(self, sources: Sequence[ScenarioSource], weights: Sequence[float]) -> None:
        w = np.asarray(weights, dtype=np.float64)
        if len(sources) == 0 or w.shape != (len(sources),):
            raise ConfigError("MixtureSource needs one weight per source and at least one source")
        if (w < 0).any() or not w.sum() > 0 or not np.isfinite(w).all():
            raise ConfigError(f"mixture weights must be finite, >= 0 and not all 0, got {list(w)}")
        self.sources = list(sources)
        self.probabilities = w / w.sum()

    def sample(self, n: int, rng: np.random.Generator) -> ScenarioSet:
        """Draw ``n`` scenarios; row j comes from the source chosen for it.

        Sources that are empty right now (a :class:`ScenarioPool` before the first
        falsification) are skipped and the other weights renormalised.

        Raises:
            ConfigError: If every source with a positive weight is empty.
        """
        sizes = [len(s) if hasattr(s, "__len__") else 1 for s in self.sources]
        p = np.where(np.array(sizes) > 0, self.probabilities, 0.0)
        if not p.sum() > 0:
            raise ConfigError("every scenario source of the mixture is empty")
        choice = rng.choice(len(self.sources), size=n, p=p / p.sum())
        parts, positions = [], []
        for i, source in enumerate(self.sources):
            rows = np.flatnonzero(choice == i)
            if rows.size:
                parts.append(source.sample(int(rows.size), rng))
                positions.append(rows)
        joined = ScenarioSet.concatenate(parts, name="mixture")
        return joined[np.argsort(np.concatenate(positions), kind="stable")]
