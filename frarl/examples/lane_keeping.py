"""Lane keeping under road curvature and crosswind: a second non-car-following FRARL example.

A car drives at a constant 20 m/s (72 km/h, a rural road) and steers to stay centred in its
3.5 m lane; the road bends (curvature ``kappa(t)``, 1/m) and a crosswind ``w(t)`` (m/s,
positive from the right, pushing the car left) blows across it. The scenario is what
:func:`search_space` decodes: the initial lateral offset ``offset0`` and heading error
``heading0``, and two input signals, ``curvature`` and ``wind``, one sample per 0.1 s step over
10 s (200 m of road). Sample k of each is the road's curvature at the car and the crosswind
during step k.

**Dynamics.** A *dynamic* (not kinematic) single-track model: a crosswind is a lateral
force, which a kinematic bicycle (no tyre slip, velocity along the wheels) cannot carry, and at
20 m/s tyre slip shapes the response to it. The linear bicycle of Rajamani (*Vehicle Dynamics
and Control*, 2nd ed., 2012, sec. 2.3, linear tyres ``F = C alpha``) in road-error coordinates
(his eq. 2.45 up to the change of variables ``e1' = v_y + V e_psi``), with the state offset
``e_y`` (m, left of the lane centre), heading error ``e_psi`` (rad), body lateral velocity
``v_y`` (m/s) and yaw rate ``r`` (rad/s)::

    e_y'   = v_y + V e_psi
    e_psi' = r - V kappa
    m (v_y' + V r) = F_f + F_r + F_w
    I_z r'         = l_f F_f - l_r F_r + l_w F_w
    F_f = C_f (delta - (v_y + l_f r) / V),   F_r = -C_r (v_y - l_r r) / V

with Rajamani's sedan (m = 1573 kg, I_z = 2873 kg m^2, l_f = 1.1 m, l_r = 1.58 m, 80,000 N/rad
per tyre, so axle stiffnesses C_f = C_r = 160,000 N/rad). The crosswind force acts ``l_w`` =
0.3 m ahead of the centre of gravity (a car's aerodynamic centre lies forward)::

    F_w = 0.5 rho A (V^2 + w^2) c_y atan(w / V)

(rho = 1.2 kg/m^3, frontal area A = 2.2 m^2, side-force slope c_y = 2.5 per rad of the
relative wind angle: about 0.04 per degree, the order reported for passenger cars; at w = 20
m/s that is 2.1 kN, 1.3 m/s^2). Inputs are held over each step (zero-order hold) and the
linear system is stepped exactly: ``x_{k+1} = A_d x_k + B_d (delta_k, kappa_k, F_w,k)``,
``[A_d B_d] = expm([[A, B], [0, 0]] dt)``. The action ``u`` in [-1, 1] is the road-wheel
steering angle ``delta = u * max_steer`` (0.1 rad).

**Reward** per step: ``1 - 0.5 min((e_y / 0.85)^2, 1) - 0.1 ((delta_k - delta_{k-1}) /
max_steer)^2`` (centred, smooth steering), in [0.1, 1]. The episode terminates when the car
leaves the road (``|e_y| > 3`` m) and truncates after 100 steps. Progress is implicit: the
speed is fixed, so no slower, safer option exists; holding the wheel still drives off the
road in any bend or crosswind; and as every step alive earns at least 0.1, ending the episode
early never pays.

**Observation** (scaled to order 1, clipped to +-10): ``e_y / 0.85``, ``e_psi / 0.05``,
``v_y``, ``r / 0.2``, ``delta / max_steer`` and the curvature now, 1 s and 2 s ahead (a
camera's preview of the road: samples k, k + 10, k + 20 of the scenario's ``curvature``, the
last sample beyond its end) over 0.01. The wind is not observed (no car measures it); the
policy sees its effect.

**Naturalistic scenarios** (``reset()`` without a scenario, :func:`naturalistic_scenarios`):
the road is a sequence of straights, clothoids and arcs, as rural roads are designed
(curvature linear in arc length along a clothoid; the German RAL 2012 guideline for rural roads
asks for clothoid parameters ``R/3 <= A <= R``, so a clothoid of length ``A^2 / R`` between
``R/9`` and ``R``), with radii log-uniform in [250, 1500] m and straights of 50-300 m, of which
the car sees a random 200 m window; the crosswind is a mean ``U(-4, 4)`` m/s plus Dryden
turbulence and, with probability 0.3, a mild discrete gust. Dryden (MIL-F-8785C, low
altitude): the along-wind component is white noise through ``sigma sqrt(2 L / (pi V)) / (1 +
(L / V) s)``; at h = 6.6 ft (2 m) its scale is ``L = h / (0.177 + 0.000823 h)^1.2`` = 15.5 m
and its intensity ``sigma = 0.1 W20 / (0.177 + 0.000823 h)^0.4`` = 1.5 m/s for light
turbulence (W20 = 15 knots), sampled exactly as an AR(1) with ``a = exp(-V dt / L)``. A
discrete gust has the ``1 - cos`` shape of the airworthiness gust criteria (EASA CS-25.341):
``w = (U / 2)(1 - cos(2 pi (t - t0) / T))`` for ``t0 <= t <= t0 + T``; mild ones have U in
[1, 4] m/s, T in [1, 3] s. :func:`held_out_scenarios` is the test set: the same, with a
fraction ``p_strong`` of rarer strong events, a strong gust (U in [8, 16] m/s) or a tight bend
(radius 100-200 m), or both.

The spec (``lane_keeping.mtl``): ``G (abs(offset) < 0.85)`` (a 1.8 m wide car stays inside its
3.5 m lane).

>>> env = LaneKeepingEnv()
>>> obs, info = env.reset(seed=0, options={"scenario": {
...     "offset0": 0.2, "heading0": 0.0, "curvature": np.zeros(101), "wind": np.zeros(101)}})
>>> info["signals"]["offset"], obs.shape
(0.2, (8,))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.linalg import expm, solve_discrete_are

from frarl.examples.disturbances import (
    dryden_scale_and_intensity,
    dryden_turbulence,
    free_switching_steps,
    one_minus_cos_gust,
    per_step,
)
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import InputSignal, SearchSpace

DT = 0.1
STEPS = 100
SPEED = 20.0
HALF_LANE = 0.85  # m: the spec's bound on |offset| (3.5 m lane, 1.8 m car)
ROAD_EDGE = 3.0  # m: beyond it the car has left the road (termination)
PREVIEW = (10, 20)  # steps ahead of the curvature preview (1 s, 2 s)
SPEC_PATH = Path(__file__).with_name("lane_keeping.mtl")
CONFIG_PATH = Path(__file__).with_name("lane_keeping.yaml")
SCENARIO_NAMES = ("offset0", "heading0", "curvature", "wind")

#: Rajamani's sedan (module docstring) and the crosswind's aerodynamics.
VEHICLE = {"m": 1573.0, "iz": 2873.0, "lf": 1.1, "lr": 1.58, "cf": 160_000.0, "cr": 160_000.0}
AERO = {"rho": 1.2, "area": 2.2, "slope": 2.5, "lw": 0.3}

#: Dryden turbulence at 2 m (6.6 ft), MIL-F-8785C low altitude, light (W20 = 15 kn = 7.7 m/s).
_DRYDEN = dryden_scale_and_intensity(2.0, 7.7)
DRYDEN_SCALE = _DRYDEN["scale_u"]  # m (15.5)
DRYDEN_SIGMA = _DRYDEN["sigma_u"]  # m/s (1.5)


def search_space(
    curvature_bound: float = 0.02,
    wind_bound: float = 20.0,
    control_points: int = 8,
    offset_bound: float = 0.3,
    heading_bound: float = 0.02,
    interpolation: str = "pchip",
) -> SearchSpace:
    """The falsifier's space: the initial offset and heading, curvature and wind (pchip default).

    Curvature within +-0.02 1/m (radius >= 50 m, 8 m/s^2 at 20 m/s: the dry-road friction
    limit, beyond the naturalistic roads; an adversary's envelope, in which
    :func:`reference_controller` still keeps the lane), wind within +-20 m/s.
    """
    return SearchSpace(
        initial={
            "offset0": (-offset_bound, offset_bound),
            "heading0": (-heading_bound, heading_bound),
        },
        inputs={
            "curvature": InputSignal((-curvature_bound, curvature_bound), control_points,
                                     interpolation),
            "wind": InputSignal((-wind_bound, wind_bound), control_points, interpolation),
        },
        horizon=STEPS * DT,
        dt=DT,
    )  # fmt: skip


def adversary_spaces() -> list[SearchSpace]:
    """The spaces a FRARL adversary attacks in turn, all in :func:`search_space`'s box.

    :func:`search_space` (pchip); the same bounds and knots as equal steps (curvature and
    wind step at 8 instants); and steps with their switch times searched too
    (:func:`~frarl.examples.disturbances.free_switching_steps`: 16 segments of at least
    5/32 s). A policy hardened against smooth signals alone was broken by equal steps, and
    one hardened against both by free-switching steps (docs/frarl_domains.md);
    :func:`reference_controller` keeps the lane under all three.
    """
    box = search_space()
    return [box, search_space(interpolation="constant"), free_switching_steps(box)]


def road_curvature(
    rng: np.random.Generator, radius: tuple[float, float] = (250.0, 1500.0)
) -> np.ndarray:
    """Curvature at the car, samples 0..STEPS, of a random window of a clothoid road.

    The road alternates straight (50-300 m), clothoid (curvature linear from 0 to ``1/R``,
    length ``A^2 / R`` with ``A ~ U(R/3, R)``), arc (radius R log-uniform in ``radius``, a
    random sign, 50-300 m), clothoid back to 0; the window of ``STEPS * DT * SPEED`` m starts
    at a uniform point of the first 600 m.
    """
    window = STEPS * SPEED * DT
    knots_s, knots_k = [0.0], [0.0]
    while knots_s[-1] < 600.0 + window:
        r = float(np.exp(rng.uniform(np.log(radius[0]), np.log(radius[1]))))
        k = rng.choice([-1.0, 1.0]) / r
        clothoid = rng.uniform(r / 3.0, r) ** 2 / r
        for length, value in (
            (rng.uniform(50.0, 300.0), 0.0),  # straight, ending at curvature 0
            (clothoid, k),  # clothoid into the arc
            (rng.uniform(50.0, 300.0), k),  # arc
            (clothoid, 0.0),  # clothoid out
        ):
            knots_s.append(knots_s[-1] + length)
            knots_k.append(value)
    start = rng.uniform(0.0, 600.0)
    s = start + SPEED * DT * np.arange(STEPS + 1)
    return np.interp(s, knots_s, knots_k)


def gust(amplitude: float, start: float, duration: float) -> np.ndarray:
    """A ``1 - cos`` gust (CS-25.341 shape) sampled at the step times: ``(U/2)(1 - cos ...)``."""
    return one_minus_cos_gust(np.arange(STEPS + 1) * DT, amplitude, start, duration)


def crosswind(rng: np.random.Generator, p_gust: float = 0.3) -> np.ndarray:
    """A naturalistic crosswind: mean ``U(-4, 4)`` m/s, Dryden turbulence, maybe a mild gust."""
    turbulence = dryden_turbulence(
        rng, STEPS + 1, sigma=DRYDEN_SIGMA, scale=DRYDEN_SCALE, speed=SPEED, dt=DT
    )
    wind = rng.uniform(-4.0, 4.0) + turbulence
    if rng.random() < p_gust:
        u = rng.uniform(1.0, 4.0) * rng.choice([-1.0, 1.0])
        wind += gust(u, rng.uniform(0.0, STEPS * DT - 3.0), rng.uniform(1.0, 3.0))
    return wind


def naturalistic_scenarios(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """``n`` naturalistic scenarios (module docstring), batched (names -> (n,) or (n, 101))."""
    return {
        "offset0": rng.uniform(-0.2, 0.2, size=n),
        "heading0": rng.uniform(-0.01, 0.01, size=n),
        "curvature": np.stack([road_curvature(rng) for _ in range(n)]),
        "wind": np.stack([crosswind(rng) for _ in range(n)]),
    }


def held_out_scenarios(n: int, seed: int = 0, *, p_strong: float = 0.3) -> dict[str, np.ndarray]:
    """A held-out test set: naturalistic scenarios, a fraction ``p_strong`` with a rare event.

    Each rare event is a strong ``1 - cos`` gust (U in [8, 16] m/s, random sign, T in [1, 3]
    s), a tight bend (the road redrawn with radii 100-200 m) or both (a third each). Every
    signal is clipped to :func:`search_space`'s bounds, so the set lies inside the space.
    """
    rng = np.random.default_rng(seed)
    test = naturalistic_scenarios(rng, n)
    for i in np.flatnonzero(rng.random(n) < p_strong):
        kind = int(rng.integers(3))  # 0: gust, 1: bend, 2: both
        if kind != 1:
            u = rng.uniform(8.0, 16.0) * rng.choice([-1.0, 1.0])
            test["wind"][i] += gust(u, rng.uniform(0.0, STEPS * DT - 3.0), rng.uniform(1.0, 3.0))
        if kind != 0:
            test["curvature"][i] = road_curvature(rng, radius=(100.0, 200.0))
    space = search_space()
    for name, signal in space.inputs.items():
        test[name] = np.clip(test[name], *signal.bounds)
    return test


def discretise(dt: float = DT, speed: float = SPEED) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)`` of the exact zero-order-hold step of the bicycle (module docstring).

    State ``(e_y, e_psi, v_y, r)``, input ``(delta, kappa, F_w)``.
    """
    m, iz, lf, lr = VEHICLE["m"], VEHICLE["iz"], VEHICLE["lf"], VEHICLE["lr"]
    cf, cr, lw, v = VEHICLE["cf"], VEHICLE["cr"], AERO["lw"], speed
    a = np.array([
        [0.0, v, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, -(cf + cr) / (m * v), (lr * cr - lf * cf) / (m * v) - v],
        [0.0, 0.0, (lr * cr - lf * cf) / (iz * v), -(lf * lf * cf + lr * lr * cr) / (iz * v)],
    ])  # fmt: skip
    b = np.array([
        [0.0, 0.0, 0.0],
        [0.0, -v, 0.0],
        [cf / m, 0.0, 1.0 / m],
        [lf * cf / iz, 0.0, lw / iz],
    ])  # fmt: skip
    block = np.zeros((7, 7))
    block[:4, :4], block[:4, 4:] = a, b
    exact = expm(block * dt)
    return exact[:4, :4], exact[:4, 4:]


def wind_force(w: float, speed: float = SPEED) -> float:
    """The crosswind's side force, N: ``0.5 rho A (V^2 + w^2) c_y atan(w / V)``."""
    return (
        0.5
        * AERO["rho"]
        * AERO["area"]
        * (speed * speed + w * w)
        * AERO["slope"]
        * float(np.arctan2(w, speed))
    )


def reference_controller(max_steer: float = 0.1) -> Callable[[np.ndarray], np.ndarray]:
    """A hand-designed policy (batched ``obs -> u``): LQR feedback plus curvature feed-forward.

    ``delta = -K x + (L + K_us V^2) kappa``: ``K`` the discrete LQR gain of the exact step for
    the state ``x = (e_y, e_psi, v_y, r)`` (weights ``diag(1/0.3^2, 1/0.05^2, 0.1, 0.1)`` on
    the state, ``1/0.02^2`` on delta), the feed-forward the bicycle's steady-state steering
    for curvature ``kappa`` (Rajamani sec. 3.2, understeer gradient ``K_us = m (l_r / C_f -
    l_f / C_r) / L``). It observes what a policy observes (no wind). A witness that the spec
    holds on :func:`search_space` (docs/frarl_domains.md), not a baseline of the study.
    """
    ad, bd = discretise()
    b = bd[:, :1]
    q, r = np.diag([1 / 0.3**2, 1 / 0.05**2, 0.1, 0.1]), np.array([[1 / 0.02**2]])
    p = solve_discrete_are(ad, b, q, r)
    gain = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ ad)[0]
    wheelbase = VEHICLE["lf"] + VEHICLE["lr"]
    understeer = VEHICLE["m"] * (VEHICLE["lr"] / VEHICLE["cf"] - VEHICLE["lf"] / VEHICLE["cr"])
    feedforward = wheelbase + understeer / wheelbase * SPEED**2
    unscale = np.array([HALF_LANE, 0.05, 1.0, 0.2])  # observation -> state (see _obs)

    def act(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, 8)
        delta = -(obs[:, :4] * unscale) @ gain + feedforward * 0.01 * obs[:, 5]
        return np.clip(delta / max_steer, -1.0, 1.0)[:, None]

    return act


class LaneKeepingEnv(gym.Env):
    """Lane keeping under curvature and crosswind (module docstring), a scenario env for FRARL.

    Args:
        max_steer: Road-wheel steering angle at ``u = 1``, rad.
        render_mode: None or ``"rgb_array"`` (a 64 x 64 frame: the lane from above, the car
            as a black block at its offset).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 -- gymnasium
    #: Seconds per step (as gymnasium's classic-control envs say it): the search space's dt.
    dt = DT

    def __init__(self, max_steer: float = 0.1, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode '{render_mode}' (known: rgb_array)")
        if not max_steer > 0.0:
            raise ConfigError(f"max_steer must be > 0 rad, got {max_steer}")
        self.render_mode, self.max_steer = render_mode, float(max_steer)
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(8,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._ad, self._bd = discretise()
        self._curvature = np.zeros(STEPS + 1)
        self._wind = np.zeros(STEPS + 1)
        self._next: dict[str, float] = {}
        self.state = np.zeros(4)
        self.steer = self.ay = 0.0
        self.t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start from ``options["scenario"]`` (:data:`SCENARIO_NAMES`) or a naturalistic one."""
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario")
        if scenario is None:
            drawn = naturalistic_scenarios(self.np_random, 1)
            scenario = {name: values[0] for name, values in drawn.items()}
        if not isinstance(scenario, Mapping) or not set(SCENARIO_NAMES) <= set(scenario):
            raise ConfigError(
                "options['scenario'] needs 'offset0' (m), 'heading0' (rad), 'curvature' (1/m "
                "per step) and 'wind' (m/s per step)"
            )
        self._curvature = per_step(scenario["curvature"], STEPS + 1)
        self._wind = per_step(scenario["wind"], STEPS + 1)
        self.state = np.array([float(scenario["offset0"]), float(scenario["heading0"]), 0.0, 0.0])
        self.steer = self.ay = 0.0
        self.t = 0
        self._next = {}
        return self._obs(), {"signals": self._signals()}

    def episode_state(self) -> dict[str, np.ndarray]:
        """The episode in flight (the optional resume hook of the scenario-env protocol)."""
        return {
            "state": self.state.copy(),
            "steer": np.array(self.steer),
            "ay": np.array(self.ay),
            "t": np.array(self.t),
            "curvature": self._curvature.copy(),
            "wind": self._wind.copy(),
            "next": np.array([self._next.get("curvature", np.nan), self._next.get("wind", np.nan)]),
        }

    def restore_episode_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Continue the episode :meth:`episode_state` captured."""
        self.state = np.array(state["state"], dtype=np.float64)
        self.steer, self.ay, self.t = float(state["steer"]), float(state["ay"]), int(state["t"])
        self._curvature = np.array(state["curvature"], dtype=np.float64)
        self._wind = np.array(state["wind"], dtype=np.float64)
        pending = np.asarray(state["next"], dtype=np.float64)
        names = ("curvature", "wind")
        self._next = {n: float(v) for n, v in zip(names, pending, strict=True) if not np.isnan(v)}

    def set_next_input(self, inputs: Mapping[str, float]) -> None:
        """Override the curvature and/or wind of the next step only (RARL's adversary).

        The curvature preview still shows the scenario's own road: an adversary that bends the
        road step by step is not seen coming.
        """
        self._next = {name: float(inputs[name]) for name in ("curvature", "wind") if name in inputs}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Steer for one 0.1 s step on the scenario's road, in its wind."""
        u = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        k = min(self.t, STEPS)
        self._curvature[k] = self._next.get("curvature", self._curvature[k])
        self._wind[k] = self._next.get("wind", self._wind[k])
        self._next = {}
        previous, self.steer = self.steer, u * self.max_steer
        force = wind_force(self._wind[k])
        inputs = np.array([self.steer, self._curvature[k], force])
        self.state = self._ad @ self.state + self._bd @ inputs
        self.ay = self._lateral_acceleration(force)
        self.t += 1
        offset = float(self.state[0])
        # Python bools, not numpy's: SB3's check_env and the Gymnasium API ask for bool
        terminated = bool(abs(offset) > ROAD_EDGE)
        truncated = bool(self.t >= STEPS)
        steering = (self.steer - previous) / self.max_steer
        reward = 1.0 - 0.5 * min((offset / HALF_LANE) ** 2, 1.0) - 0.1 * steering**2
        return self._obs(), float(reward), terminated, truncated, {"signals": self._signals()}

    def _lateral_acceleration(self, force: float) -> float:
        """``(F_f + F_r + F_w) / m`` at the current state and steering, m/s^2."""
        _, _, vy, r = self.state
        front = VEHICLE["cf"] * (self.steer - (vy + VEHICLE["lf"] * r) / SPEED)
        rear = -VEHICLE["cr"] * (vy - VEHICLE["lr"] * r) / SPEED
        return float((front + rear + force) / VEHICLE["m"])

    def _obs(self) -> np.ndarray:
        ey, epsi, vy, r = self.state
        ahead = [self._curvature[min(self.t + p, STEPS)] for p in (0, *PREVIEW)]
        raw = [ey / HALF_LANE, epsi / 0.05, vy, r / 0.2, self.steer / self.max_steer]
        raw += [kappa / 0.01 for kappa in ahead]
        return np.clip(np.array(raw, dtype=np.float32), -10.0, 10.0)

    def _signals(self) -> dict[str, float]:
        k = min(self.t, STEPS)
        return {
            "offset": float(self.state[0]),
            "heading": float(self.state[1]),
            "steer": self.steer,
            "ay": self.ay,
            "curvature": float(self._curvature[k]),
            "wind": float(self._wind[k]),
        }

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: a 64 x 64 x 3 uint8 frame, lane edges grey, the car black."""
        if self.render_mode != "rgb_array":
            return None
        frame = np.full((64, 64, 3), 255, dtype=np.uint8)
        scale = 8.0  # pixels per metre: the 3.5 m lane is 28 px wide, centred
        for edge in (-1.75, 1.75):
            frame[:, round(32 + edge * scale) % 64] = 160
        x = int(np.clip(round(32 - float(self.state[0]) * scale), 3, 60))
        frame[28:36, x - 3 : x + 4] = 0
        return frame
