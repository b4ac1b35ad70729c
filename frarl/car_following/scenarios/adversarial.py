"""Adversarial scenarios set directly by an adversary (e.g. a falsifier), and a pool of them.

In FRARL (paper, section "Falsification-Based RARL", Algorithm 1) the falsifier proposes the
leader's initial position and velocity x0 and its acceleration sequence u; the environment is
re-initialised with them. :func:`adversarial_scenarios` turns such proposals into a
:class:`~frarl.car_following.scenarios.base.ScenarioSet` that respects the physics: accelerations
are clipped to ``lead_accel_bounds`` (braking at most a_max), leader velocities to >= 0, and the
initial gap is raised to ``max(s_safe, min_start_gap)`` (the paper: "the leading vehicle is
initially at least as far away from the ego vehicle as the safe distance"). :class:`ScenarioPool`
keeps the most recent ones for training to mix in.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    CarFollowingParams,
    place_leader,
    start_gap_floor,
)
from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError


def adversarial_scenarios(
    gap0: ArrayLike,
    v_lead0: ArrayLike,
    lead_accel: ArrayLike,
    v_ego0: ArrayLike | None = None,
    params: CarFollowingParams = DEFAULT_PARAMS,
) -> ScenarioSet:
    """Build physically valid scenarios from an adversary's proposal.

    Args:
        gap0: Proposed initial gaps (N,), m; raised to the start floor.
        v_lead0: Proposed initial leader velocities (N,), m/s; clipped to >= 0.
        lead_accel: Proposed leader accelerations (N, L), m/s^2 at 25 Hz; clipped to the
            leader's bounds, and brought to ``params.max_steps`` columns: longer sequences are
            cut, shorter ones hold their last value (zero-order hold).
        v_ego0: Initial ego velocities (N,), default = v_lead0.
        params: World constants.

    Returns:
        The scenarios, with fixed (never sampled) initial gaps.
    """
    acc = np.asarray(lead_accel, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] < 1:
        raise ConfigError(f"lead_accel must have shape (N, L >= 1), got {acc.shape}")
    steps = params.max_steps
    if acc.shape[1] < steps:
        acc = np.concatenate([acc, np.repeat(acc[:, -1:], steps - acc.shape[1], axis=1)], axis=1)
    acc = np.clip(acc[:, :steps], *params.lead_accel_bounds)
    v_lead = np.maximum(np.asarray(v_lead0, dtype=np.float64).reshape(-1), 0.0)
    v_ego = v_lead if v_ego0 is None else np.asarray(v_ego0, dtype=np.float64).reshape(-1)
    gap = np.asarray(gap0, dtype=np.float64).reshape(-1)
    if np.isnan(gap).any():
        raise ConfigError("adversarial initial gaps must be given (no NaN)")
    gap = place_leader(gap, v_ego, v_lead, params)
    return ScenarioSet(acc, v_lead, gap, v_ego, name="adversarial")


def scenarios_from_values(
    values: Mapping[str, ArrayLike], params: CarFollowingParams = DEFAULT_PARAMS
) -> ScenarioSet:
    """Car-following scenarios from what a search space decodes (the scenario-env protocol).

    ``values`` holds ``v_lead0`` (N,), optionally ``v_ego0`` (N,, default v_lead0), the initial
    gap as ``gap_offset`` (metres above the start floor max(s_safe, 1 m), as
    :class:`~frarl.car_following.envs.closed_loop.ClosedLoopSystem` places the leader) or ``gap0``
    (metres), and ``a_lead`` (N, T): the leader's acceleration per 25 Hz step (the first
    ``max_steps`` samples are used, so an env replays a falsifier's simulation step for step).
    Scalars and 1-D ``a_lead`` count as one scenario.

    Raises:
        ConfigError: If a value is missing.
    """
    missing = [name for name in ("v_lead0", "a_lead") if name not in values]
    if missing or not ("gap_offset" in values or "gap0" in values):
        raise ConfigError(
            "a car-following scenario needs v_lead0, a_lead and gap_offset or gap0; "
            f"got {sorted(values)}"
        )
    v_lead0 = np.maximum(np.asarray(values["v_lead0"], dtype=np.float64).reshape(-1), 0.0)
    v_ego0 = (
        np.asarray(values["v_ego0"], dtype=np.float64).reshape(-1) if "v_ego0" in values else None
    )
    if "gap_offset" in values:
        v_follow = v_lead0 if v_ego0 is None else v_ego0
        offset = np.maximum(np.asarray(values["gap_offset"], dtype=np.float64).reshape(-1), 0.0)
        gap0 = start_gap_floor(v_follow, v_lead0, params) + offset
    else:
        gap0 = np.asarray(values["gap0"], dtype=np.float64).reshape(-1)
    accel = np.atleast_2d(np.asarray(values["a_lead"], dtype=np.float64))[:, : params.max_steps]
    return adversarial_scenarios(gap0, v_lead0, accel, v_ego0, params=params)


class ScenarioPool:
    """A bounded first-in-first-out pool of scenarios; a :class:`ScenarioSource` once non-empty.

    Args:
        capacity: Maximum number of scenarios kept (the oldest are dropped first).
    """

    def __init__(self, capacity: int = 10_000) -> None:
        if capacity < 1:
            raise ConfigError(f"pool capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._set: ScenarioSet | None = None

    def __len__(self) -> int:
        return 0 if self._set is None else len(self._set)

    def add(self, scenarios: ScenarioSet) -> None:
        """Append scenarios, dropping the oldest beyond ``capacity``."""
        joined = scenarios if self._set is None else ScenarioSet.concatenate([self._set, scenarios])
        self._set = joined[max(0, len(joined) - self.capacity) :]
        self._set.name = "pool"

    @property
    def scenarios(self) -> ScenarioSet:
        """The pooled scenarios (raises ConfigError while empty)."""
        if self._set is None:
            raise ConfigError("the scenario pool is empty")
        return self._set

    def sample(self, n: int, rng: np.random.Generator) -> ScenarioSet:
        """Draw ``n`` pooled scenarios uniformly with replacement."""
        return self.scenarios.sample(n, rng)
