"""Held-out scenario families: leader behaviours no training or falsification here draws from.

Issue 12 judges a policy on scenario families it never saw. Each family below is *physically
solvable* under the paper's own model, so a failure is the policy's, not the world's: the pair
starts no closer than eq. (12)'s safe distance (``place_leader``'s floor), and the leader never
brakes harder than ``a_max``, so an ego that brakes at ``a_max`` at once never collides
(eq. 12 is exactly the distance that manoeuvre needs, with the reaction delay ``delta`` as
margin). The families, at the env's 25 Hz over 20 s (500 steps):

- ``emergency_stop``: a fast leader (25-40 m/s) cruises 0.5-8 s, then brakes at a constant
  6-10 m/s^2 to a full stop and stays stopped. Starts at the safe distance plus 0-5 m.
- ``stop_and_go``: a slow leader (3-15 m/s) in a queue: brake at 2-5 m/s^2 to a stop, stand
  0.5-3 s, pull away at 1-3 m/s^2 for 2-5 s, repeat. Starts at the safe distance plus 0-5 m.
- ``cut_in``: a slower vehicle (0-8 m/s slower than the 20-35 m/s ego) appears exactly at the
  safe distance (a cut-in that leaves the legal minimum), then brakes at 0-6 m/s^2 for 0.5-3 s
  and holds its speed.
- ``brake_pulses``: a leader at 15-35 m/s alternates 1-3 s full-``a_max`` pulses with 1-4 s of
  mild acceleration (0-2 m/s^2), the worst case the safe distance allows, repeatedly.

>>> families = heldout_families(4, seed=0)
>>> sorted(families)
['brake_pulses', 'cut_in', 'emergency_stop', 'stop_and_go']
>>> bool((families["emergency_stop"].lead_accel >= -10.0).all())
True
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, CarFollowingParams, start_gap_floor
from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError

#: Steps per second of the scenario sequences (the env's 25 Hz).
RATE = 25


def _steps(seconds: np.ndarray | float) -> np.ndarray:
    return np.maximum(1, np.round(np.asarray(seconds) * RATE).astype(np.int64))


def _integrate_stop(v0: float, accel: np.ndarray, dt: float) -> np.ndarray:
    """Clip ``accel`` so the leader's speed never goes below 0 (it stays stopped)."""
    out = accel.copy()
    v = v0
    for k, a in enumerate(accel):
        if v + a * dt < 0.0:
            out[k] = -v / dt
        v = max(0.0, v + out[k] * dt)
    return out


def _emergency_stop(rng: np.random.Generator, length: int, p: CarFollowingParams) -> tuple:
    v0 = rng.uniform(25.0, 40.0)
    accel = np.zeros(length)
    start = int(_steps(rng.uniform(0.5, 8.0)))
    accel[start:] = -rng.uniform(6.0, p.a_max)
    return v0, v0, rng.uniform(0.0, 5.0), accel


def _stop_and_go(rng: np.random.Generator, length: int, p: CarFollowingParams) -> tuple:
    v0 = rng.uniform(3.0, 15.0)
    pieces: list[np.ndarray] = []
    v = v0
    while sum(len(x) for x in pieces) < length:
        brake = rng.uniform(2.0, 5.0)
        pieces.append(np.full(int(_steps(v / brake)) + 1, -brake))
        pieces.append(np.zeros(int(_steps(rng.uniform(0.5, 3.0)))))
        go, go_time = rng.uniform(1.0, 3.0), rng.uniform(2.0, 5.0)
        pieces.append(np.full(int(_steps(go_time)), go))
        v = go * go_time
    accel = np.concatenate(pieces)[:length]
    return v0, v0, rng.uniform(0.0, 5.0), accel


def _cut_in(rng: np.random.Generator, length: int, p: CarFollowingParams) -> tuple:
    v_ego = rng.uniform(20.0, 35.0)
    v_lead = v_ego - rng.uniform(0.0, 8.0)
    accel = np.zeros(length)
    accel[: int(_steps(rng.uniform(0.5, 3.0)))] = -rng.uniform(0.0, 6.0)
    return v_lead, v_ego, 0.0, accel


def _brake_pulses(rng: np.random.Generator, length: int, p: CarFollowingParams) -> tuple:
    v0 = rng.uniform(15.0, 35.0)
    pieces: list[np.ndarray] = []
    while sum(len(x) for x in pieces) < length:
        pieces.append(np.full(int(_steps(rng.uniform(1.0, 3.0))), -p.a_max))
        pieces.append(np.full(int(_steps(rng.uniform(1.0, 4.0))), rng.uniform(0.0, 2.0)))
    return v0, v0, rng.uniform(0.0, 5.0), np.concatenate(pieces)[:length]


#: Family name -> generator of one scenario ``(v_lead0, v_ego0, extra gap above the floor,
#: leader acceleration sequence)``.
FAMILIES: dict[str, Callable[[np.random.Generator, int, CarFollowingParams], tuple]] = {
    "emergency_stop": _emergency_stop,
    "stop_and_go": _stop_and_go,
    "cut_in": _cut_in,
    "brake_pulses": _brake_pulses,
}


def heldout_family(
    name: str, n: int, *, seed: int = 0, params: CarFollowingParams = DEFAULT_PARAMS
) -> ScenarioSet:
    """``n`` scenarios of one held-out family (see the module docstring), seeded.

    The initial gap is ``max(s_safe(v_ego0, v_lead0), min_start_gap) + extra`` (eq. 12), fixed
    in the set, and the leader's accelerations are clipped so it stops instead of reversing
    (the simulator would stop it anyway; clipping makes the stored sequence the applied one).

    Raises:
        ConfigError: Unknown family or ``n < 1``.
    """
    if name not in FAMILIES:
        raise ConfigError(f"unknown held-out family {name!r}; known: {', '.join(FAMILIES)}")
    if n < 1:
        raise ConfigError(f"a held-out family needs n >= 1 scenarios, got {n}")
    rng = np.random.default_rng([seed, list(FAMILIES).index(name)])
    length = params.max_steps
    rows = [FAMILIES[name](rng, length, params) for _ in range(n)]
    v_lead0 = np.array([r[0] for r in rows])
    v_ego0 = np.array([r[1] for r in rows])
    gap0 = start_gap_floor(v_ego0, v_lead0, params) + np.array([r[2] for r in rows])
    accel = np.stack(
        [_integrate_stop(r[0], np.maximum(r[3], -params.a_max), params.dt) for r in rows]
    )
    return ScenarioSet(accel, v_lead0, gap0=gap0, v_ego0=v_ego0, name=name)


def heldout_families(
    n: int, *, seed: int = 0, params: CarFollowingParams = DEFAULT_PARAMS
) -> dict[str, ScenarioSet]:
    """Every held-out family with ``n`` scenarios each, by name."""
    return {name: heldout_family(name, n, seed=seed, params=params) for name in FAMILIES}
