"""Step rewards of the braking-assistance (BA) and adaptive-cruise-control (ACC) systems.

Both are evaluated on the state *after* a step (the transition's result), batched over pairs.
Paper: shared/paper/frarl.tex, eqs. (13) and (14).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import UnknownNameError

FloatArray = NDArray[np.float64]

#: The two systems of the paper.
SYSTEMS: tuple[str, ...] = ("ba", "acc")


def check_system(system: str) -> str:
    """Return ``system`` lower-cased, or raise :class:`UnknownNameError` with a suggestion."""
    name = system.lower()
    if name not in SYSTEMS:
        raise UnknownNameError("system", system, SYSTEMS)
    return name


def ba_reward(failed: NDArray[np.bool_]) -> FloatArray:
    """Eq. (13): ``r_BA = -1`` if the ego drives in reverse or collides, else 0.

    Args:
        failed: ``collision | reverse`` per pair, shape (B,).
    """
    return np.where(failed, -1.0, 0.0)


def acc_cases(
    failed: NDArray[np.bool_],
    gap: FloatArray,
    s_safe: FloatArray,
    v_ego: FloatArray,
    v_lead: FloatArray,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which of eq. (14)'s middle cases holds: ``(too_close, too_slow)`` masks.

    ``too_close``: not failed and ``gap < s_safe``; ``too_slow``: not failed, not too close
    and ``v_ego < v_lead``. A step in neither (and not failed) is eq. (14)'s zero case.
    """
    too_close = ~np.asarray(failed) & (gap < s_safe)
    too_slow = ~np.asarray(failed) & ~too_close & (v_ego < v_lead)
    return too_close, too_slow


def acc_reward(
    failed: NDArray[np.bool_],
    gap: FloatArray,
    s_safe: FloatArray,
    v_ego: FloatArray,
    v_lead: FloatArray,
) -> FloatArray:
    """Eq. (14), whose cases are tried in order (the first that holds gives the reward).

    - ``-1`` if the ego drives in reverse or collides;
    - ``-0.1 exp(-5 s / s_safe)`` if ``s < s_safe`` (s = gap);
    - ``-0.05 exp(-5 v_ego / v_lead)`` if ``v_ego < v_lead`` (reached only when s >= s_safe:
      the paper's text says this term penalises driving slower than the leader "if the
      distance is greater than the safe distance");
    - ``0`` otherwise.

    Division is safe: s < s_safe with s > 0 implies s_safe > 0, and v_ego < v_lead with
    v_ego >= 0 (no reverse) implies v_lead > 0.
    """
    too_close, too_slow = acc_cases(failed, gap, s_safe, v_ego, v_lead)
    # Divide only where a term applies (elsewhere the ratio is 0), so unused entries can
    # neither divide by zero nor overflow the exponential.
    zeros = np.zeros(np.shape(gap))
    close = np.divide(gap, s_safe, out=zeros.copy(), where=too_close)
    slow = np.divide(v_ego, v_lead, out=zeros, where=too_slow)
    close_term = -0.1 * np.exp(-5.0 * close)
    slow_term = -0.05 * np.exp(-5.0 * slow)
    return np.where(
        failed, -1.0, np.where(too_close, close_term, np.where(too_slow, slow_term, 0.0))
    )


def action_rate_term(
    a_before: FloatArray,
    a_after: FloatArray,
    accel_bounds: tuple[float, float],
    weight: float,
) -> FloatArray:
    """Smoothness term ``-w ((a_t - a_{t-1}) / (a_hi - a_lo))^2`` of the ego's acceleration.

    Not in the paper (issue 12): the falsifier's counterexamples to FRARL are a mean action
    that chatters between the bounds next to a stopped leader (``a_ego`` is an observation, so
    the policy can lock into a limit cycle). The term costs at most ``w`` per step, for a full
    swing ``a_lo -> a_hi``; one switch from coasting to full braking costs ``w / 4``. The
    accelerations are the recorded (effective) ones, so a held ego at v = 0 pays nothing for
    braking on. Evaluation, the falsifier and the paper's rewards (eqs. 13-14) never see it.

    Args:
        a_before: ``a_ego`` before the step, shape (B,), m/s^2.
        a_after: ``a_ego`` after the step, shape (B,), m/s^2.
        accel_bounds: The ego's acceleration range ``(a_lo, a_hi)``.
        weight: w >= 0 (0: the term is exactly 0).
    """
    lo, hi = accel_bounds
    change = (np.asarray(a_after, dtype=np.float64) - a_before) / (hi - lo)
    return -float(weight) * change * change


def keep_up_term(
    failed: NDArray[np.bool_],
    gap: FloatArray,
    s_safe: FloatArray,
    v_ego: FloatArray,
    v_lead: FloatArray,
    bonus: float,
) -> FloatArray:
    """Keep-up bonus ``+b`` on the steps where eq. (14) gives 0 (its last case), else 0.

    Not in the paper (issue 12): eq. (14) charges a step in which the ego is slower than the
    leader (at a safe distance) at least ``0.05 e^{-5} ~ 3.4e-4`` however small the deficit,
    and nothing once ``v_ego >= v_lead``. Trained against a falsifier, FRARL's ACC policies
    settle at ~0.9 v_lead for whole episodes (gap growing by tens of metres): ~4e-4 per step
    is below what PPO's advantage estimates resolve next to the -1 of a failure. The bonus
    pays ``b`` on exactly the steps eq. (14) rewards with 0: not failed, ``gap >= s_safe``
    and ``v_ego >= v_lead``. It is a reward, not a penalty, so it can only make a failure
    (which ends the episode and forfeits later bonuses) costlier. Training only: evaluation,
    the falsifier and the paper's rewards never see it.

    Args:
        failed: ``collision | reverse`` per pair after the step, shape (B,).
        gap: The gap after the step, shape (B,), m.
        s_safe: The safe distance of eq. (12) after the step, shape (B,), m.
        v_ego: The ego's speed after the step, shape (B,), m/s.
        v_lead: The leader's speed after the step, shape (B,), m/s.
        bonus: b >= 0 (0: the term is exactly 0).
    """
    too_close, too_slow = acc_cases(failed, gap, s_safe, v_ego, v_lead)
    keeps_up = ~np.asarray(failed) & ~too_close & ~too_slow
    return np.where(keeps_up, float(bonus), 0.0)


def training_reward(
    system: str,
    failed: NDArray[np.bool_],
    a_before: FloatArray,
    sim: Any,
    accel_bounds: tuple[float, float],
    *,
    action_rate_weight: float,
    keep_up_bonus: float,
) -> FloatArray:
    """The reward both envs pay for one step of ``sim``: eq. (13)/(14) plus training terms.

    :func:`step_reward` of the state after the step, plus :func:`action_rate_term` (weight
    ``action_rate_weight``) and :func:`keep_up_term` (``keep_up_bonus``); a term whose weight
    is 0 is skipped, so with both 0 this is the paper's reward unchanged.

    Args:
        system: ``"ba"`` or ``"acc"`` (:func:`check_system`).
        failed: ``collision | reverse`` per pair after the step, shape (B,).
        a_before: ``a_ego`` before the step, shape (B,).
        sim: The simulator after the step (``gap``, ``s_safe``, ``v_ego``, ``v_lead``,
            ``a_ego``; :class:`frarl.car_following.envs.dynamics.CarFollowingBatch`).
        accel_bounds: The ego's acceleration range.
        action_rate_weight: w of :func:`action_rate_term` (0: skipped).
        keep_up_bonus: b of :func:`keep_up_term` (0: skipped).
    """
    shaping: FloatArray | float = 0.0
    if action_rate_weight:
        shaping = shaping + action_rate_term(a_before, sim.a_ego, accel_bounds, action_rate_weight)
    if keep_up_bonus:
        shaping = shaping + keep_up_term(
            failed, sim.gap, sim.s_safe, sim.v_ego, sim.v_lead, keep_up_bonus
        )
    reward = step_reward(system, failed, sim.gap, sim.s_safe, sim.v_ego, sim.v_lead)
    return reward + shaping


def step_reward(
    system: str,
    failed: NDArray[np.bool_],
    gap: FloatArray,
    s_safe: FloatArray,
    v_ego: FloatArray,
    v_lead: FloatArray,
) -> FloatArray:
    """Eq. (13), :func:`ba_reward`, for ``"ba"``; eq. (14), :func:`acc_reward`, for ``"acc"``.

    Raises:
        UnknownNameError: For any other system (:func:`check_system`): an unknown name is an
            error, never ACC's reward.
    """
    rewards = {
        "ba": lambda: ba_reward(failed),
        "acc": lambda: acc_reward(failed, gap, s_safe, v_ego, v_lead),
    }
    return rewards[check_system(system)]()
