"""A safety shield: runtime assurance that overrides a car-following policy (a *baseline*).

Issue 12 asks for the shield as a clearly labelled baseline beside FRARL, never mixed into
FRARL's numbers: it shows what a hand-written monitor on top of any policy buys, and what it
costs in reward. :func:`shielded` wraps a batched policy ``obs (B, 5) -> actions (B, 1)``:

- **distance rule** (one step ahead): the policy's acceleration ``a`` is applied for one step
  of ``dt`` against the worst leader the model allows (braking at ``a_max`` to a stop); if the
  state it reaches is inside eq. (12)'s safe distance plus ``margin``,
  ``gap' < (v_ego'^2 - v_lead'^2) / (2 a_max) + v_ego' delta + margin``, the action is replaced
  by full braking (``-1``, i.e. ``-a_max`` with the paper's bounds). Braking at ``a_max`` from
  the safe distance never collides with a leader that brakes no harder (that is what eq. 12
  measures). Checking the current state instead is not enough: a policy that chatters
  between full throttle and full brake at standstill creeps into a stopped leader while
  every sampled state is outside the safe distance;
- **standstill rule**: an action that would take ``v_ego`` below 0 within the step
  (``v_ego + a dt < 0``) is replaced by the one that stops just above 0 (0 below 1e-6 m/s), so
  the point mass of the paper's model never reverses.

The shield reads the state from the observation (paper Table I: ``gap``, ``v_ego - v_lead``,
``v_ego`` scaled by :data:`~frarl.car_following.envs.dynamics.OBSERVATION_SCALE`), so it needs no
access to the simulator and wraps any policy, trained or hand-written.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    OBSERVATION_SCALE,
    CarFollowingParams,
    accel_to_action,
    action_to_accel,
    advance,
    safe_distance,
)
from frarl.policy import deterministic_policy

Policy = Callable[[np.ndarray], np.ndarray]

#: Relative slack of the standstill rule: float32 observations round v_ego by ~6e-8.
STOP_SLACK = 1e-5
#: Below this speed (m/s) the standstill rule coasts (a = 0) instead of braking the rest away:
#: the geometric approach to 0 would otherwise reach float32's denormals and round below 0.
STOP_SPEED = 1e-6


def unsafe_next(
    gap: np.ndarray,
    v_ego: np.ndarray,
    v_lead: np.ndarray,
    accel: np.ndarray,
    margin: float,
    params: CarFollowingParams,
) -> np.ndarray:
    """Whether one step at ``accel`` against a leader braking at ``a_max`` ends inside eq. (12).

    Both vehicles advance by the exact constant-acceleration step of
    :func:`~frarl.car_following.envs.dynamics.advance` (stopping at v = 0), and the result is
    compared with ``safe_distance(v_ego', v_lead') + margin``.
    """
    dt = params.dt
    s_ego, v_ego1 = advance(np.zeros_like(gap), v_ego, accel, dt, stop_at_zero=True)
    s_lead, v_lead1 = advance(gap, v_lead, np.full_like(gap, -params.a_max), dt, stop_at_zero=True)
    limit = safe_distance(v_ego1, v_lead1, params.a_max, params.delta) + margin
    return s_lead - s_ego < limit


def shielded(
    policy: Any, *, margin: float = 0.0, params: CarFollowingParams = DEFAULT_PARAMS
) -> Policy:
    """Wrap ``policy`` (an SB3 model or a batched callable) in the safety shield above.

    Args:
        policy: The policy to guard; SB3 models act deterministically.
        margin: Extra distance in metres added to eq. (12) before the shield brakes.
        params: The world constants (``a_max``, ``delta``, ``dt``, acceleration bounds).

    Returns:
        A batched policy ``obs (B, 5) float32 -> actions (B, 1)`` in [-1, 1].
    """
    act = deterministic_policy(policy)
    scale = OBSERVATION_SCALE.astype(np.float64)

    def guarded(obs: np.ndarray) -> np.ndarray:
        actions = np.asarray(act(obs), dtype=np.float64).reshape(-1, 1)
        features = np.asarray(obs, dtype=np.float64) * scale
        gap, v_rel, v_ego = features[:, 0], features[:, 1], features[:, 2]
        wanted = action_to_accel(actions[:, 0], params.ego_accel_bounds)
        accel = np.where(
            unsafe_next(gap, v_ego, v_ego - v_rel, wanted, margin, params),
            params.ego_accel_bounds[0],
            wanted,
        )
        # the observed speed is float32-rounded: stop a hair above 0 rather than below it
        stopping = np.where(
            v_ego > STOP_SPEED, -np.maximum(v_ego, 0.0) * (1.0 - STOP_SLACK) / params.dt, 0.0
        )
        accel = np.where(v_ego + accel * params.dt < 0.0, stopping, accel)
        return accel_to_action(accel, params.ego_accel_bounds).reshape(-1, 1).astype(np.float32)

    return guarded
