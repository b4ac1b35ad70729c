"""Batched closed-loop rollouts of a policy over many scenarios (evaluation, falsification).

One loop, :func:`run_closed_loop`, steps a
:class:`~frarl.car_following.envs.dynamics.CarFollowingBatch` with a policy until every pair's
episode has ended, accumulating per-episode returns, outcomes, lengths and safe-distance violations
(the paper's evaluation counts, section "Evaluation"), and optionally recording every signal as a
batched :class:`mtlfalsify.Trace`. After its episode ends a pair is frozen: every signal holds its
value at the terminal sample, so a collision stays visible to ``G(...)`` specifications until the
end of the trace.

A policy is any callable ``obs (B, 5) float32 -> actions (B, 1)`` in [-1, 1] (numpy or
anything ``np.asarray`` accepts). Only the pairs still running are passed to it.

>>> import numpy as np
>>> from frarl.car_following.scenarios import ScenarioSet
>>> coast = lambda obs: np.zeros((len(obs), 1), dtype=np.float32)
>>> res = rollout("ba", coast, ScenarioSet(np.zeros((2, 500)), [20.0, 30.0], [30.0, 30.0]))
>>> res.outcome_names()
['time_limit', 'lane_end']
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    SIGNAL_NAMES,
    CarFollowingBatch,
    CarFollowingParams,
    Outcome,
    action_to_accel,
)
from frarl.car_following.envs.rewards import check_system, step_reward
from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError
from mtlfalsify.trace import Trace

Policy = Callable[[NDArray[np.float32]], object]
#: Compact the simulator once at most this share of its pairs is still running.
COMPACT_SHARE = 0.75


@dataclass(frozen=True)
class RolloutResult:
    """Per-episode results of a batched rollout (arrays of shape (N,)).

    Attributes:
        returns: Undiscounted episode return (sum of step rewards).
        outcomes: Final :class:`Outcome` code (int8).
        steps: Episode length in steps.
        safe_distance_violations: Number of steps after which ``gap < s_safe``.
        collided: ``gap <= 0`` at the end.
        reversed: ``v_ego < 0`` at the end (both can hold at once).
        gap0: The initial gaps used (sampled ones included).
        trace: The batched trace (N, T) when recorded, else None.
    """

    returns: NDArray[np.float64]
    outcomes: NDArray[np.int8]
    steps: NDArray[np.int64]
    safe_distance_violations: NDArray[np.int64]
    collided: NDArray[np.bool_]
    reversed: NDArray[np.bool_]
    gap0: NDArray[np.float64]
    trace: Trace | None = None

    def __len__(self) -> int:
        return int(self.returns.size)

    def driven(self, *names: str) -> tuple[NDArray[np.bool_], list[NDArray[np.float64]]]:
        """The recorded signals ``names`` as ``(N, T)`` float arrays, and the driven steps.

        Step t of episode i (1 <= t <= steps_i) is sample t of its trace, the state after the
        step (as the rewards read it); ``driven`` is True exactly there.

        Raises:
            ConfigError: If the rollout was not recorded (``rollout(..., record=True)``).
        """
        if self.trace is None:
            raise ConfigError("this needs a recorded rollout (rollout(..., record=True))")
        signals = [np.asarray(self.trace[name], dtype=np.float64) for name in names]
        t = np.arange(len(self.trace.times))[None, :]
        return (t >= 1) & (t <= self.steps[:, None]), signals

    def outcome_names(self) -> list[str]:
        """Outcome codes as lower-case names (``"collision"``, ``"lane_end"``, ...)."""
        return [Outcome(int(c)).name.lower() for c in self.outcomes]

    @property
    def collision_rate(self) -> float:
        """Share of episodes that ended in a collision."""
        return float(np.mean(self.collided)) if len(self) else 0.0

    @property
    def reverse_rate(self) -> float:
        """Share of episodes in which the ego drove backwards."""
        return float(np.mean(self.reversed)) if len(self) else 0.0


def run_closed_loop(
    system: str, policy: Policy, sim: CarFollowingBatch, n_steps: int, *, record: bool = False
) -> tuple[dict[str, NDArray], dict[str, NDArray] | None]:
    """Step ``sim`` (already reset) under ``policy`` for at most ``n_steps`` steps.

    Pairs whose episode has ended are frozen; once at most ``COMPACT_SHARE`` of the simulated
    pairs are still running, the simulator is compacted to them, so a batch where most
    episodes end early stops paying for the finished ones.

    Returns:
        ``(stats, signals)``: stats has returns, outcomes, steps, safe_distance_violations,
        collided, reversed (each (B,)); signals maps ``SIGNAL_NAMES`` to (B, n_steps + 1)
        arrays when ``record`` (each pair holding its terminal sample after its end), else
        None.
    """
    system = check_system(system)
    n = sim.n
    bounds = sim.params.ego_accel_bounds
    # Per-row statistics of the rows currently simulated; written to `stats` at `origin`
    # (None = the identity) whenever the simulator is compacted, and at the end.
    local = {
        "returns": np.zeros(n),
        "steps": np.zeros(n, dtype=np.int64),
        "safe_distance_violations": np.zeros(n, dtype=np.int64),
        # Every episode takes at least one step, as in the gymnasium env (a reset state is
        # never terminal, even a leader placed beyond the lane end).
        "outcomes": np.zeros(n, dtype=np.int8),
        "collided": sim.gap <= 0.0,
        "reversed": sim.v_ego < 0.0,
        "end_step": np.zeros(n, dtype=np.int64),  # sample index of the final state
    }
    stats = {k: v.copy() for k, v in local.items()}
    origin: NDArray[np.int64] | None = None
    running = local["outcomes"] == Outcome.RUNNING
    out: dict[str, NDArray] | None = None
    if record:
        out = {k: np.empty((n, n_steps + 1)) for k in SIGNAL_NAMES}
        for name, value in sim.signals().items():
            out[name][:, 0] = value
    last = 0
    for k in range(n_steps):
        if not running.any():
            break
        obs = sim.observe()
        if running.all():
            accel = action_to_accel(np.asarray(policy(obs), dtype=np.float64).reshape(-1), bounds)
            code = sim.step(accel)
        else:
            rows = np.flatnonzero(running)
            accel = np.zeros(sim.n)
            chosen = np.asarray(policy(obs[rows]), dtype=np.float64).reshape(rows.size)
            accel[rows] = action_to_accel(chosen, bounds)
            code = sim.step(accel, running)
        failed = (code == Outcome.COLLISION) | (code == Outcome.REVERSE)
        gap, s_safe = sim.gap, sim.s_safe
        reward = step_reward(system, failed, gap, s_safe, sim.v_ego, sim.v_lead)
        local["returns"] += np.where(running, reward, 0.0)
        local["steps"] += running
        local["safe_distance_violations"] += running & (gap < s_safe)
        last = k + 1
        if out is not None:  # frozen rows rewrite their held values, which is harmless
            where = slice(None) if origin is None else origin
            for name, value in sim.signals().items():
                out[name][where, last] = value
        ended = running & (code != Outcome.RUNNING)
        if ended.any():
            local["outcomes"] = np.where(ended, code, local["outcomes"])
            local["end_step"][ended] = last
            local["collided"] |= ended & (gap <= 0.0)
            local["reversed"] |= ended & (sim.v_ego < 0.0)
            running &= ~ended
            if running.sum() <= COMPACT_SHARE * sim.n:
                _flush(stats, local, origin)
                keep = np.flatnonzero(running)
                sim, running = sim.take(keep), running[keep]
                local = {key: v[keep] for key, v in local.items()}
                origin = keep if origin is None else origin[keep]
    local["end_step"][running] = last
    _flush(stats, local, origin)
    end_step = stats.pop("end_step")
    if out is not None:  # hold every pair's terminal sample until the end of the trace
        hold = np.minimum(np.arange(n_steps + 1)[None, :], end_step[:, None])
        out = {name: np.take_along_axis(v, hold, axis=1) for name, v in out.items()}
    stats["outcomes"] = stats["outcomes"].astype(np.int8)
    return stats, out


def _flush(stats: dict[str, NDArray], local: dict[str, NDArray], origin: NDArray | None) -> None:
    for key, value in local.items():
        if origin is None:
            stats[key][:] = value
        else:
            stats[key][origin] = value


def rollout(
    system: str,
    policy: Policy,
    scenarios: ScenarioSet,
    batch_size: int | None = None,
    *,
    seed: int = 0,
    record: bool = False,
    params: CarFollowingParams = DEFAULT_PARAMS,
) -> RolloutResult:
    """Run ``policy`` on every scenario of ``scenarios`` (batched) and collect the results.

    Args:
        system: ``"ba"`` or ``"acc"`` (selects the reward).
        policy: ``obs (B, 5) float32 -> actions (B, 1)`` in [-1, 1].
        scenarios: The scenarios; NaN initial gaps are sampled from ``seed``.
        batch_size: Scenarios simulated together (None = all at once).
        seed: Seed for sampled initial gaps (same seed, same gaps).
        record: Also return the batched trace of every episode (memory: 8 signals x N x
            (max_steps + 1) float64, about 900 MB for 28,037 scenarios).
        params: World constants.
    """
    n = len(scenarios)
    if n == 0:
        raise ConfigError("rollout needs at least one scenario")
    size = n if batch_size is None else max(1, int(batch_size))
    rng = np.random.default_rng(seed)
    parts, gaps, signals = [], [], []
    for start in range(0, n, size):
        chunk = scenarios[start : start + size]
        sim = CarFollowingBatch(len(chunk), params)
        gaps.append(
            sim.reset(
                chunk.gap0,
                chunk.v_lead0,
                chunk.v_ego0,
                chunk.lead_accel,
                rng=rng,
            )
        )
        stats, sig = run_closed_loop(system, policy, sim, params.max_steps, record=record)
        parts.append(stats)
        signals.append(sig)
    joined = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    trace = None
    if record:
        times = np.arange(params.max_steps + 1) * params.dt
        trace = Trace(times, {k: np.concatenate([s[k] for s in signals]) for k in SIGNAL_NAMES})
    return RolloutResult(gap0=np.concatenate(gaps), trace=trace, **joined)
