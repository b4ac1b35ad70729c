"""The batched car-following simulator: B ego/leader point-mass pairs stepped at once in numpy.

This is the one implementation of the physics; the gymnasium env (B = 1), the SB3 VecEnv
(B = n_envs), the closed-loop falsification system and the evaluation rollout all step a
:class:`CarFollowingBatch`. Paper: shared/paper/frarl.tex, section "Environment".

Coordinates. Positions are longitudinal, in metres along a straight lane of ``lane_length``.
``s_ego`` is the ego's *front* bumper and ``s_lead`` the leader's *rear* bumper, so the
bumper-to-bumper gap is ``gap = s_lead - s_ego`` and vehicle lengths never enter the physics
(this is the paper's convention: the leader starts at ``s_ego + s_safe + U[0, 40]``).

Integration. Each step of ``dt`` applies a constant acceleration (zero-order hold) and advances
position and velocity with the exact constant-acceleration update

    v' = v + a dt,     s' = s + v dt + a dt^2 / 2.

By default (``standstill="reverse"``, the paper's model) the ego is *not* clamped at v = 0: a
point mass that keeps braking at standstill drives backwards, and ``v_ego < 0`` is the paper's
"reverse" failure (eq. 9), so it must stay visible. With ``standstill="hold"`` the ego's brakes
hold it at v = 0 as a real car's do: it stops exactly like the leader (below) and its recorded
acceleration is the effective one; "reverse" then cannot happen, so a failure that remains is
the policy's, not the point-mass model's. The leader never reverses (real lead vehicles
stop): when ``v + a dt < 0`` it stops exactly at ``s + v^2 / (2 |a|)`` and stays at v = 0;
its *effective* acceleration ``(v' - v) / dt`` is what is recorded and observed.

Accelerations at a sample. Sample k holds the state at ``t_k = k dt``; its ``a_ego``/``a_lead``
are the accelerations applied over the previous step (the point-mass state (s, v, a) as in
CommonRoad), zero at k = 0. So the observation is causal and the trace of a batch, the env
and the VecEnv agree sample for sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from frarl.actions import action_to_bounds
from frarl.registration import CAR_FOLLOWING_MAX_STEPS, STANDSTILL_MODES
from mtlfalsify.errors import ConfigError

FloatArray = NDArray[np.float64]

#: Names of the signals recorded at every sample, in the order of :meth:`CarFollowingBatch.signals`.
SIGNAL_NAMES: tuple[str, ...] = (
    "gap",
    "v_ego",
    "v_lead",
    "a_ego",
    "a_lead",
    "s_safe",
    "s_ego",
    "s_lead",
)

#: Observation features (paper Table I) and the scale each is divided by.
OBSERVATION_FEATURES: tuple[str, ...] = ("gap", "v_ego - v_lead", "v_ego", "a_lead", "a_ego")
OBSERVATION_SCALE = np.array([50.0, 10.0, 30.0, 10.0, 10.0], dtype=np.float32)
#: Scaled observations are clipped to [-OBSERVATION_BOUND, OBSERVATION_BOUND] (finite Box).
OBSERVATION_BOUND = 50.0


class Outcome(IntEnum):
    """Why an episode is over after a step (``RUNNING`` while it is not)."""

    RUNNING = 0
    COLLISION = 1  # gap <= 0: terminated
    REVERSE = 2  # v_ego < 0: terminated
    LANE_END = 3  # leader's rear bumper reached the lane end: truncated
    TIME_LIMIT = 4  # max_steps (or the end of the leader's acceleration sequence): truncated


@dataclass(frozen=True)
class CarFollowingParams:
    """Every constant of the car-following world (defaults are the paper's).

    Attributes:
        dt: Step length in seconds (25 Hz, as HighD).
        max_steps: Episode length limit in steps (500 steps = 20 s).
        lane_length: Lane length in metres; the episode is truncated when the leader's rear
            bumper reaches it.
        a_max: Maximum deceleration of both vehicles, m/s^2 (eq. 12).
        delta: Reaction delay of the follower in eq. (12), seconds.
        ego_start: Initial position of the ego's front bumper, metres.
        gap_margin: Width of the initial-gap interval [s_safe, s_safe + gap_margin], metres.
        min_start_gap: Floor of the initial gap, metres: eq. (12) is <= 0 when the leader is
            much faster than the ego, and a start at gap <= 0 would be a collision.
        ego_accel_bounds: Ego acceleration range (lo < 0 < hi), m/s^2. The lower bound is
            -a_max because eq. (12) assumes the ego can brake at a_max; the upper bound 10 is
            the original code's symmetric range (a realistic car reaches 3-5 m/s^2; a
            stronger ego never makes the safety task harder, so the paper's value is kept).
        lead_accel_bounds: Physical range the leader's acceleration is clipped to, m/s^2;
            braking is limited by the shared a_max.
        standstill: What braking at v_ego = 0 does: ``"reverse"`` (the paper's point mass
            drives backwards, the reproduction default) or ``"hold"`` (the brakes hold the
            ego at 0, as the leader's do).
    """

    dt: float = 0.04
    max_steps: int = CAR_FOLLOWING_MAX_STEPS  # 500 (frarl.registration: gymnasium's limit)
    lane_length: float = 600.0
    a_max: float = 10.0
    delta: float = 0.3
    ego_start: float = 10.0
    gap_margin: float = 40.0
    min_start_gap: float = 1.0
    ego_accel_bounds: tuple[float, float] = (-10.0, 10.0)
    lead_accel_bounds: tuple[float, float] = (-10.0, 10.0)
    standstill: str = "reverse"

    def __post_init__(self) -> None:
        """Reject constants that make the world meaningless."""
        positive = {"dt": self.dt, "lane_length": self.lane_length, "a_max": self.a_max}
        for name, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{name} must be > 0, got {value}")
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.delta < 0 or self.gap_margin < 0 or self.min_start_gap <= 0:
            raise ConfigError("delta and gap_margin must be >= 0 and min_start_gap > 0")
        lo, hi = self.ego_accel_bounds
        if not lo < 0 < hi:
            raise ConfigError(f"ego_accel_bounds must satisfy lo < 0 < hi, got {(lo, hi)}")
        lo, hi = self.lead_accel_bounds
        if not lo <= 0 <= hi:
            raise ConfigError(f"lead_accel_bounds must satisfy lo <= 0 <= hi, got {(lo, hi)}")
        if self.standstill not in STANDSTILL_MODES:
            raise ConfigError(
                f"standstill must be one of {', '.join(STANDSTILL_MODES)}, got {self.standstill!r}"
            )


DEFAULT_PARAMS = CarFollowingParams()


def safe_distance(
    v_follow: ArrayLike, v_lead: ArrayLike, a_max: float = 10.0, delta: float = 0.3
) -> FloatArray:
    """Safe distance of eq. (12): ``(v_f^2 - v_l^2) / (2 a_max) + v_f delta``.

    Args:
        v_follow: Follower (ego) velocity v_f, m/s.
        v_lead: Leader velocity v_l, m/s.
        a_max: Shared maximum deceleration, m/s^2.
        delta: Reaction delay of the follower, s.

    Returns:
        The safe distance in metres (float64 array, or float for scalars); it is negative
        when the leader is much faster than the follower.
    """
    vf = np.asarray(v_follow, dtype=np.float64)
    vl = np.asarray(v_lead, dtype=np.float64)
    return (vf * vf - vl * vl) / (2.0 * a_max) + vf * delta


def start_gap_floor(
    v_ego0: ArrayLike, v_lead0: ArrayLike, params: CarFollowingParams
) -> FloatArray:
    """The closest admissible initial gap: ``max(s_safe(v_ego0, v_lead0), min_start_gap)``."""
    s_safe = safe_distance(v_ego0, v_lead0, params.a_max, params.delta)
    return np.maximum(s_safe, params.min_start_gap)


def place_leader(
    gap0: ArrayLike,
    v_ego0: ArrayLike,
    v_lead0: ArrayLike,
    params: CarFollowingParams,
    rng: np.random.Generator | None = None,
) -> FloatArray:
    """Initial gaps under the paper's start rule ("never closer than the safe distance").

    A NaN entry of ``gap0`` means "sample": ``floor + U[0, gap_margin]`` with
    ``floor = start_gap_floor(...)``, i.e. the leader starts in
    ``[s_ego + s_safe, s_ego + s_safe + 40]`` (section "Environment"). Given gaps are raised
    to the floor (an adversary cannot start the leader inside the safe distance).

    Raises:
        ConfigError: If a gap must be sampled and no ``rng`` is given.
    """
    gap = np.array(gap0, dtype=np.float64, ndmin=1)
    floor = np.broadcast_to(start_gap_floor(v_ego0, v_lead0, params), gap.shape)
    sample = np.isnan(gap)
    if sample.any():
        if rng is None:
            raise ConfigError("initial gaps marked for sampling (NaN) need an rng")
        gap[sample] = floor[sample] + params.gap_margin * rng.random(int(sample.sum()))
    return np.maximum(gap, floor)


def action_to_accel(action: ArrayLike, bounds: tuple[float, float]) -> FloatArray:
    """Map a normalised action u in [-1, 1] to an acceleration (piecewise linear, 0 -> 0).

    ``a = u * hi`` for u >= 0 and ``a = -u * lo`` for u < 0 (u is clipped to [-1, 1] first), so
    an untrained zero-mean policy coasts whatever the bounds, and u = +-1 are the bounds
    (:func:`frarl.actions.action_to_bounds`, the map RARL's adversary uses too).
    """
    return action_to_bounds(action, bounds)


def accel_to_action(accel: ArrayLike, bounds: tuple[float, float]) -> FloatArray:
    """Inverse of :func:`action_to_accel` (accelerations outside the bounds are clipped)."""
    lo, hi = bounds
    a = np.clip(np.asarray(accel, dtype=np.float64), lo, hi)
    return np.where(a >= 0.0, a / hi, -a / lo)


def advance(
    s: FloatArray, v: FloatArray, a: FloatArray, dt: float, *, stop_at_zero: bool
) -> tuple[FloatArray, FloatArray]:
    """One exact constant-acceleration step: ``v + a dt`` and ``s + v dt + a dt^2 / 2``.

    With ``stop_at_zero`` (the leader, which has v >= 0), a vehicle whose velocity would cross
    zero stops at ``s + v^2 / (2 |a|)`` (the closed-form stopping distance) with v = 0.
    """
    v1 = v + a * dt
    s1 = s + v * dt + 0.5 * a * dt * dt
    if stop_at_zero:
        stops = v1 < 0.0
        if stops.any():
            denominator = np.where(stops, -2.0 * a, 1.0)
            s1 = np.where(stops, s + v * v / denominator, s1)
            v1 = np.where(stops, 0.0, v1)
    return s1, v1


class CarFollowingBatch:
    """State of B ego/leader pairs and their step function (no Python loop over pairs).

    Args:
        n: Batch size B.
        params: World constants.

    Attributes:
        s_ego, v_ego, a_ego, s_lead, v_lead, a_lead: State arrays, shape (B,), float64.
        t: Steps taken since each pair's reset, shape (B,), int64.
        horizon: Steps each pair may take, ``min(max_steps, len(lead_accel))``, shape (B,).
        lead_accel: The leader's (clipped) acceleration sequences, shape (B, max_steps): a
            writable view of time-major storage (step k of every pair is contiguous, so a
            synchronous batch reads one row per step instead of gathering B strided values).
    """

    def __init__(self, n: int, params: CarFollowingParams = DEFAULT_PARAMS) -> None:
        if n < 1:
            raise ConfigError(f"batch size must be >= 1, got {n}")
        self.n = n
        self.params = params
        self.s_ego = np.full(n, params.ego_start)
        self.v_ego = np.zeros(n)
        self.a_ego = np.zeros(n)
        self.s_lead = np.full(n, params.ego_start + params.min_start_gap)
        self.v_lead = np.zeros(n)
        self.a_lead = np.zeros(n)
        self.t = np.zeros(n, dtype=np.int64)
        self.horizon = np.full(n, params.max_steps, dtype=np.int64)
        self._accel_by_step = np.zeros((params.max_steps, n))
        self._rows = np.arange(n)
        # Column of each row in the (possibly shared) storage; the identity unless `take`.
        self._cols = self._rows
        self._identity = True

    @property
    def lead_accel(self) -> FloatArray:
        """The leader accelerations as (B, max_steps): a writable view (a copy after take)."""
        return self._accel_by_step.T if self._identity else self._accel_by_step[:, self._cols].T

    def set_next_lead_accel(self, accel: ArrayLike) -> None:
        """Replace the leader acceleration (B,) that the next :meth:`step` applies.

        For adversaries that control the leader online (RARL): the value is clipped to
        ``lead_accel_bounds`` and overrides the scenario for this step only.
        """
        lo, hi = self.params.lead_accel_bounds
        column = np.minimum(self.t, self.params.max_steps - 1)
        value = np.asarray(accel, dtype=np.float64).reshape(self.n)
        self._accel_by_step[column, self._cols] = np.minimum(np.maximum(value, lo), hi)

    def reset(
        self,
        gap0: ArrayLike,
        v_lead0: ArrayLike,
        v_ego0: ArrayLike,
        lead_accel: ArrayLike,
        rows: ArrayLike | None = None,
        rng: np.random.Generator | None = None,
    ) -> FloatArray:
        """Start new episodes in ``rows`` (all rows when None); return the gaps used.

        Args:
            gap0: Initial gaps, shape (k,); NaN = sample (see :func:`place_leader`).
            v_lead0: Initial leader velocities (k,), m/s, >= 0.
            v_ego0: Initial ego velocities (k,), m/s.
            lead_accel: Leader accelerations (k, L) at 25 Hz, L >= 1; step i applies column i.
                Clipped to ``lead_accel_bounds``; an episode lasts at most min(L, max_steps).
            rows: Which pairs to reset.
            rng: Random generator for sampled gaps.

        Raises:
            ConfigError: On shapes that do not match, negative leader velocities, or an
                empty acceleration sequence.
        """
        p = self.params
        idx = self._rows if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)
        k = idx.size
        v_lead0 = np.broadcast_to(np.asarray(v_lead0, dtype=np.float64), (k,))
        v_ego0 = np.broadcast_to(np.asarray(v_ego0, dtype=np.float64), (k,))
        acc = np.asarray(lead_accel)
        if acc.ndim != 2 or acc.shape[0] != k or acc.shape[1] < 1:
            raise ConfigError(f"lead_accel must have shape ({k}, L >= 1), got {acc.shape}")
        if not (
            np.isfinite(v_lead0).all() and np.isfinite(v_ego0).all() and np.isfinite(acc).all()
        ):
            raise ConfigError("initial velocities and leader accelerations must be finite")
        if (v_lead0 < 0).any() or (v_ego0 < 0).any():
            raise ConfigError(
                "initial velocities must be >= 0 (the episode starts driving forward)"
            )
        gap = place_leader(np.broadcast_to(gap0, (k,)), v_ego0, v_lead0, p, rng)
        length = min(acc.shape[1], p.max_steps)
        self.s_ego[idx] = p.ego_start
        self.v_ego[idx] = v_ego0
        self.a_ego[idx] = 0.0
        self.s_lead[idx] = p.ego_start + gap
        self.v_lead[idx] = v_lead0
        self.a_lead[idx] = 0.0
        self.t[idx] = 0
        self.horizon[idx] = length
        lo, hi = p.lead_accel_bounds
        if rows is None and self._identity:  # one pass, straight into the storage
            np.clip(acc[:, :length].T, lo, hi, out=self._accel_by_step[:length])
            self._accel_by_step[length:] = 0.0
        else:
            cols = self._cols[idx]
            self._accel_by_step[:length, cols] = np.clip(acc[:, :length].T, lo, hi)
            self._accel_by_step[length:, cols] = 0.0
        return gap

    def take(self, rows: ArrayLike) -> CarFollowingBatch:
        """A batch of the pairs ``rows``: copies of their state, sharing the leader sequences.

        Used to compact a rollout to its running pairs without copying (max_steps, B) of
        accelerations; the leader sequences are shared with this batch, so treat them as
        read-only in both (``reset`` or ``set_next_lead_accel`` on one changes the other).
        """
        idx = np.asarray(rows, dtype=np.int64).reshape(-1)
        out = CarFollowingBatch.__new__(CarFollowingBatch)
        out.n, out.params = idx.size, self.params
        for name in ("s_ego", "v_ego", "a_ego", "s_lead", "v_lead", "a_lead", "t", "horizon"):
            setattr(out, name, getattr(self, name)[idx])  # fancy indexing copies
        out._accel_by_step = self._accel_by_step
        out._rows = np.arange(idx.size)
        out._cols = self._cols[idx]
        out._identity = False
        return out

    @property
    def gap(self) -> FloatArray:
        """Bumper-to-bumper distance ``s_lead - s_ego``, metres."""
        return self.s_lead - self.s_ego

    @property
    def s_safe(self) -> FloatArray:
        """Safe distance of eq. (12) at the current velocities."""
        return safe_distance(self.v_ego, self.v_lead, self.params.a_max, self.params.delta)

    def observe(self) -> NDArray[np.float32]:
        """Observation (B, 5), float32: Table I features divided by ``OBSERVATION_SCALE``.

        Features: gap / 50 m, (v_ego - v_lead) / 10 m/s, v_ego / 30 m/s, a_lead / 10 m/s^2,
        a_ego / 10 m/s^2, clipped to +-``OBSERVATION_BOUND`` so they always lie in the Box.
        """
        features = np.empty((self.n, 5), dtype=np.float32)
        features[:, 0] = self.s_lead - self.s_ego
        features[:, 1] = self.v_ego - self.v_lead
        features[:, 2] = self.v_ego
        features[:, 3] = self.a_lead
        features[:, 4] = self.a_ego
        features /= OBSERVATION_SCALE
        np.maximum(features, -OBSERVATION_BOUND, out=features)
        return np.minimum(features, OBSERVATION_BOUND, out=features)

    def signals(self) -> dict[str, FloatArray]:
        """The current sample of every recorded signal (copies), names as ``SIGNAL_NAMES``."""
        return {
            "gap": self.gap,
            "v_ego": self.v_ego.copy(),
            "v_lead": self.v_lead.copy(),
            "a_ego": self.a_ego.copy(),
            "a_lead": self.a_lead.copy(),
            "s_safe": self.s_safe,
            "s_ego": self.s_ego.copy(),
            "s_lead": self.s_lead.copy(),
        }

    def step(
        self, ego_accel: ArrayLike, active: NDArray[np.bool_] | None = None
    ) -> NDArray[np.int8]:
        """Advance every pair (or only ``active`` ones) by one step; return their outcomes.

        Args:
            ego_accel: Ego accelerations (B,), m/s^2, clipped to ``ego_accel_bounds``.
            active: Optional mask (B,); inactive pairs keep their state exactly (frozen).

        Returns:
            :class:`Outcome` codes (B,) after the step (see :meth:`outcome`).
        """
        p = self.params
        lo, hi = p.ego_accel_bounds
        a_ego = np.minimum(
            np.maximum(np.asarray(ego_accel, dtype=np.float64).reshape(self.n), lo), hi
        )
        first, last = int(self.t.min()), int(self.t.max())
        if first == last:  # synchronous batch (rollouts): one contiguous row
            a_cmd = self._accel_by_step[min(first, p.max_steps - 1)]
            if not self._identity:
                a_cmd = a_cmd[self._cols]
        else:
            a_cmd = self._accel_by_step[np.minimum(self.t, p.max_steps - 1), self._cols]
        hold = p.standstill == "hold"
        s_ego, v_ego = advance(self.s_ego, self.v_ego, a_ego, p.dt, stop_at_zero=hold)
        s_lead, v_lead = advance(self.s_lead, self.v_lead, a_cmd, p.dt, stop_at_zero=True)
        if hold:  # a held ego records its effective acceleration, as the leader does
            a_ego = np.where(v_ego == 0.0, (v_ego - self.v_ego) / p.dt, a_ego)
        a_lead = (v_lead - self.v_lead) / p.dt
        if active is None:
            self.s_ego, self.v_ego, self.a_ego = s_ego, v_ego, a_ego
            self.s_lead, self.v_lead, self.a_lead = s_lead, v_lead, a_lead
            self.t += 1
        else:
            self.s_ego = np.where(active, s_ego, self.s_ego)
            self.v_ego = np.where(active, v_ego, self.v_ego)
            self.a_ego = np.where(active, a_ego, self.a_ego)
            self.s_lead = np.where(active, s_lead, self.s_lead)
            self.v_lead = np.where(active, v_lead, self.v_lead)
            self.a_lead = np.where(active, a_lead, self.a_lead)
            self.t += active
        return self.outcome()

    def outcome(self) -> NDArray[np.int8]:
        """Outcome codes of the current state, first match wins.

        COLLISION if gap <= 0, else REVERSE if v_ego < 0 (both terminate, eq. 9), else LANE_END
        if ``s_lead >= lane_length``, else TIME_LIMIT if ``t >= horizon`` (both truncate), else
        RUNNING.
        """
        code = np.zeros(self.n, dtype=np.int8)
        code[self.t >= self.horizon] = Outcome.TIME_LIMIT
        code[self.s_lead >= self.params.lane_length] = Outcome.LANE_END
        code[self.v_ego < 0.0] = Outcome.REVERSE
        code[self.gap <= 0.0] = Outcome.COLLISION
        return code
