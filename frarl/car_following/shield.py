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

#: Relative error bound of the observed ``v_ego``: the observation stores it in float32 and
#: divides it by its scale in float32 (two roundings of at most 2**-24 each), so the true
#: speed is at least ``v_obs (1 - 2**-22)``. Testing the standstill rule on the observed speed
#: itself let a full brake from an observed 0.4 m/s (0.4 m/s per 0.04 s step at a_max = 10)
#: reverse the true, slightly slower car by 6e-15 m/s.
SPEED_ROUNDING = 2.0**-22
#: Relative slack of the standstill rule's stopping deceleration (it absorbs the float32
#: rounding of the action that carries it).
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


#: The shield's default margin, metres. The shield reads the state from the float32
#: observation, so ``gap`` and the speeds it rebuilds are off by up to ``2**-24`` of their
#: size (about 3e-5 m of gap at 500 m, and 2.4e-6 m/s of speed at 40 m/s, which moves eq. (12)
#: by ``(v / a_max + delta) dv``, about 2e-5 m): braking exactly at eq. (12)'s boundary can then
#: end a rounding error inside it (a leader braking at ``a_max`` keeps the state on the
#: boundary). One millimetre covers that bound twentyfold and is nothing on the road.
DEFAULT_MARGIN = 1e-3


def shielded(
    policy: Any, *, margin: float = DEFAULT_MARGIN, params: CarFollowingParams = DEFAULT_PARAMS
) -> Policy:
    """Wrap ``policy`` (an SB3 model or a batched callable) in the safety shield above.

    Args:
        policy: The policy to guard; SB3 models act deterministically.
        margin: Extra distance in metres added to eq. (12) before the shield brakes
            (:data:`DEFAULT_MARGIN` covers the observation's float32 rounding; with 0 the
            shield rides the boundary and rounding can put it a hair inside).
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
        # the observed speed is float32-rounded, the true one at least v_low: the standstill
        # rule tests and brakes from v_low, so it stops a hair above 0 rather than below it
        v_low = np.maximum(v_ego, 0.0) * (1.0 - SPEED_ROUNDING)
        stopping = np.where(v_low > STOP_SPEED, -v_low * (1.0 - STOP_SLACK) / params.dt, 0.0)
        accel = np.where(v_low + accel * params.dt < 0.0, stopping, accel)
        return accel_to_action(accel, params.ego_accel_bounds).reshape(-1, 1).astype(np.float32)

    return guarded
