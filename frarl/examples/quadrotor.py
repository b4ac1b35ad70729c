"""A quadrotor holding station in gusty wind: a third non-car-following FRARL example.

A 1 kg quadrotor hovers at a station point (an inspection drone beside a structure) and must
stay inside a box of +-1 m horizontally and +-0.5 m vertically around it while the wind blows.
Planar (the vertical plane of the wind), with the position ``(x, z)`` from the station point
(m, ``z`` up), the velocity ``(v_x, v_z)`` and the pitch ``theta`` (rad; positive tilts the
thrust towards +x). The scenario is what :func:`search_space` decodes: the initial offsets
``x0`` and ``z0``, and two input signals, the horizontal ``wind`` and the vertical ``updraft``
(m/s), one sample per 0.05 s step over 5 s.

**Dynamics.** The model that model-predictive controllers of multirotors use (Kamel, Stastny,
Alexis, Siegwart, "Model predictive control for trajectory tracking of unmanned aerial
vehicles using ROS", 2017): the translational dynamics driven by the thrust vector, and the
attitude controller of the flight stack closed around the commanded pitch as a first-order
lag, here with time constant ``tau`` = 0.15 s::

    x' = v_x                 m v_x' = T sin(theta) + D_x
    z' = v_z                 m v_z' = T cos(theta) - m g + D_z
    theta' = (theta_cmd - theta) / tau

with quadratic drag in the air moving past the body, per axis,
``D_i = 0.5 rho (C_d A)_i |w_i - v_i| (w_i - v_i)`` (rho = 1.2 kg/m^3; ``(C_d A)_x`` = 0.05
m^2 side-on, ``(C_d A)_z`` = 0.1 m^2 from above; ``w_x`` the wind, ``w_z`` the updraft). The
action ``(a_T, a_theta)`` in [-1, 1]^2 commands the collective thrust ``T = m g (1 + 0.8 a_T)``
(thrust to weight 0.2-1.8) and the pitch ``theta_cmd = 0.5 a_theta`` rad (29 degrees, a
typical flight-stack tilt limit). Each 0.05 s step integrates the ODE by classical RK4 over
five substeps of 0.01 s, action and wind held over the step. At full tilt holding
altitude the thrust's horizontal share is ``m g tan(0.5)`` = 5.4 N, the drag of a 13.4 m/s
wind: stronger winds cannot be held for long.

**Reward** per step: ``1 - 0.5 min((x / 1)^2 + (z / 0.5)^2, 1) - 0.025 |a_k - a_{k-1}|^2``
(close to the station, smooth commands), in [0.3, 1]. The episode terminates when the drone
is lost (``|x| > 3`` or ``|z| > 2`` m) and truncates after 100 steps. There is no timid way to
be safe: hovering in place is the task, holding still (zero commands, full hover thrust)
drifts with the wind, and as every step alive earns at least 0.3, ending early never pays.

**Observation** (scaled to order 1, clipped to +-10): ``x``, ``z / 0.5``, ``v_x``, ``v_z``,
``theta / 0.5`` and the previous action. The wind is not observed (a small drone carries no
anemometer); the policy sees its effect.

**Naturalistic scenarios** (``reset()`` without a scenario, :func:`naturalistic_scenarios`):
a mean wind ``U(-3, 3)`` m/s plus Dryden turbulence at 10 m for light turbulence (MIL-F-8785C,
W20 = 15 knots: ``L_u`` = 67 m, ``sigma_u`` = 1.45 m/s, ``L_w`` = 10 m, ``sigma_w`` = 0.77
m/s; :mod:`frarl.examples.disturbances`), frozen turbulence carried past the hovering drone
by the mean wind (at least 1 m/s), and with probability 0.3 a mild ``1 - cos`` gust (U in
[1, 3] m/s, T in [1, 3] s). :func:`held_out_scenarios` is the test set: the same with a
fraction ``p_strong`` of rare strong events: a strong horizontal gust (U in [5, 9] m/s, T in
[0.5, 2] s), a strong updraft or downdraft (U in [1.5, 3] m/s, T in [1, 3] s), or both.

The spec (``quadrotor.mtl``): ``G (abs(x) < 1 and abs(z) < 0.5)``.

>>> env = QuadrotorEnv()
>>> obs, info = env.reset(seed=0, options={"scenario": {
...     "x0": 0.2, "z0": 0.0, "wind": np.zeros(101), "updraft": np.zeros(101)}})
>>> info["signals"]["x"], obs.shape
(0.2, (7,))
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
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

DT = 0.05
SUBSTEPS = 5
STEPS = 100
BOX = (1.0, 0.5)  # m: the spec's bounds on |x| and |z|
LOST = (3.0, 2.0)  # m: beyond either the drone is lost (termination)
SPEC_PATH = Path(__file__).with_name("quadrotor.mtl")
CONFIG_PATH = Path(__file__).with_name("quadrotor.yaml")
SCENARIO_NAMES = ("x0", "z0", "wind", "updraft")

#: The airframe, its flight stack's limits and its drag (module docstring).
AIRFRAME = {"m": 1.0, "g": 9.81, "tau": 0.15, "thrust_span": 0.8, "max_pitch": 0.5}
DRAG = {"rho": 1.2, "cda_x": 0.05, "cda_z": 0.1}

#: Dryden turbulence at 10 m, light (W20 = 15 kn = 7.7 m/s), MIL-F-8785C low altitude.
DRYDEN = dryden_scale_and_intensity(10.0, 7.7)


def search_space(
    wind_bound: float = 12.0,
    updraft_bound: float = 3.0,
    control_points: int = 8,
    x_bound: float = 0.2,
    z_bound: float = 0.1,
    interpolation: str = "pchip",
) -> SearchSpace:
    """The falsifier's space: the initial offsets, the wind and the updraft (pchip default).

    Wind within +-12 m/s (a strong breeze, 90 % of the 13.4 m/s that full tilt can hold; the
    naturalistic mean stays within +-3), updraft within +-3 m/s: the widest envelope in
    which :func:`reference_controller` still holds station against the falsifier (at 13 m/s
    it does not; docs/frarl_domains.md), an adversary's envelope, not a weather model.
    """
    return SearchSpace(
        initial={"x0": (-x_bound, x_bound), "z0": (-z_bound, z_bound)},
        inputs={
            "wind": InputSignal((-wind_bound, wind_bound), control_points, interpolation),
            "updraft": InputSignal((-updraft_bound, updraft_bound), control_points,
                                   interpolation),
        },
        horizon=STEPS * DT,
        dt=DT,
    )  # fmt: skip


def adversary_spaces() -> list[SearchSpace]:
    """The spaces a FRARL adversary attacks in turn, all in :func:`search_space`'s box.

    :func:`search_space` (pchip), the same knots as equal steps, and steps with their switch
    times searched too: twice the segments, each at least 1/4 of an equal one (5/64 s). Lane
    keeping's policies, trained on the first two alone, were broken by free-switching steps
    (docs/frarl_domains.md); these contain every bang-bang wind of 16 switches or fewer.
    """
    box = search_space()
    return [box, search_space(interpolation="constant"), free_switching_steps(box)]


def gust(amplitude: float, start: float, duration: float) -> np.ndarray:
    """A ``1 - cos`` gust (CS-25.341) sampled at the step times (:mod:`.disturbances`)."""
    return one_minus_cos_gust(np.arange(STEPS + 1) * DT, amplitude, start, duration)


def random_gust(
    rng: np.random.Generator, amplitudes: tuple[float, float], durations: tuple[float, float]
) -> np.ndarray:
    """A gust of amplitude ``U(*amplitudes)`` (random sign) lasting ``U(*durations)`` s."""
    u = rng.uniform(*amplitudes) * rng.choice([-1.0, 1.0])
    duration = rng.uniform(*durations)
    return gust(u, rng.uniform(0.0, STEPS * DT - duration), duration)


def naturalistic_scenarios(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """``n`` naturalistic scenarios (module docstring), batched (names -> (n,) or (n, 101))."""
    x0, z0 = rng.uniform(-0.1, 0.1, size=n), rng.uniform(-0.05, 0.05, size=n)
    wind, updraft = np.empty((n, STEPS + 1)), np.empty((n, STEPS + 1))
    for i in range(n):
        mean = rng.uniform(-3.0, 3.0)
        carried = max(abs(mean), 1.0)  # frozen turbulence passes at the mean wind
        wind[i] = mean + dryden_turbulence(
            rng, STEPS + 1, sigma=DRYDEN["sigma_u"], scale=DRYDEN["scale_u"], speed=carried, dt=DT
        )
        updraft[i] = dryden_turbulence(
            rng, STEPS + 1, sigma=DRYDEN["sigma_w"], scale=DRYDEN["scale_w"], speed=carried, dt=DT
        )
        if rng.random() < 0.3:
            wind[i] += random_gust(rng, (1.0, 3.0), (1.0, 3.0))
    return {"x0": x0, "z0": z0, "wind": wind, "updraft": updraft}


def held_out_scenarios(n: int, seed: int = 0, *, p_strong: float = 0.3) -> dict[str, np.ndarray]:
    """A held-out test set: naturalistic scenarios, a fraction ``p_strong`` with a rare event.

    Each rare event is a strong horizontal gust (U in [5, 9] m/s, T in [0.5, 2] s), a strong
    updraft or downdraft (U in [1.5, 3] m/s, T in [1, 3] s), or both (a third each). Every
    signal is clipped to :func:`search_space`'s bounds, so the set lies inside the space.
    """
    rng = np.random.default_rng(seed)
    test = naturalistic_scenarios(rng, n)
    for i in np.flatnonzero(rng.random(n) < p_strong):
        kind = int(rng.integers(3))  # 0: gust, 1: updraft, 2: both
        if kind != 1:
            test["wind"][i] += random_gust(rng, (5.0, 9.0), (0.5, 2.0))
        if kind != 0:
            test["updraft"][i] += random_gust(rng, (1.5, 3.0), (1.0, 3.0))
    for name, signal in search_space().inputs.items():
        test[name] = np.clip(test[name], *signal.bounds)
    return test


def linearised(dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)``: the hover's linearisation in still air, stepped exactly over ``dt``.

    State ``(x, z, v_x, v_z, theta)``, input the action ``(a_T, a_theta)``: ``v_x' = g theta``,
    ``v_z' = 0.8 g a_T``, ``theta' = (0.5 a_theta - theta) / tau`` (drag is second order at
    rest in still air).
    """
    g, tau = AIRFRAME["g"], AIRFRAME["tau"]
    a = np.zeros((5, 5))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 4] = g
    a[4, 4] = -1.0 / tau
    b = np.zeros((5, 2))
    b[3, 0] = AIRFRAME["thrust_span"] * g
    b[4, 1] = AIRFRAME["max_pitch"] / tau
    block = np.zeros((7, 7))
    block[:5, :5], block[:5, 5:] = a, b
    exact = expm(block * dt)
    return exact[:5, :5], exact[:5, 5:]


#: Observation -> state ``(x, z, v_x, v_z, theta)`` (see ``QuadrotorEnv._obs``).
OBS_SCALE = np.array([1.0, 0.5, 1.0, 1.0, AIRFRAME["max_pitch"]])


def reference_controller() -> Callable[[np.ndarray], np.ndarray]:
    """A hand-designed policy (batched ``obs -> a``): the hover's discrete LQR, saturated.

    ``a = clip(-K s)``, ``K`` the LQR gain of :func:`linearised` for the state weights
    ``diag(1/0.2^2, 1/0.1^2, 1/0.5^2, 1/0.5^2, 1/0.3^2)`` and input weights ``diag(1, 1)``.
    It observes what a policy observes (no wind). A witness that the spec holds on
    :func:`search_space` (docs/frarl_domains.md), not a baseline of the study.
    """
    ad, bd = linearised()
    q = np.diag([1 / 0.2**2, 1 / 0.1**2, 1 / 0.5**2, 1 / 0.5**2, 1 / 0.3**2])
    r = np.eye(2)
    p = solve_discrete_are(ad, bd, q, r)
    gain = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)

    def act(obs: np.ndarray) -> np.ndarray:
        state = np.asarray(obs, dtype=np.float64).reshape(-1, 7)[:, :5] * OBS_SCALE
        return np.clip(-state @ gain.T, -1.0, 1.0)

    return act


class QuadrotorEnv(gym.Env):
    """A quadrotor holding station in gusty wind (module docstring), a scenario env for FRARL.

    Args:
        render_mode: None or ``"rgb_array"`` (a 64 x 64 frame: the station box in grey, the
            drone as a black bar at its position and pitch).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 -- gymnasium
    #: Seconds per step (as gymnasium's classic-control envs say it): the search space's dt.
    dt = DT

    def __init__(self, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode '{render_mode}' (known: rgb_array)")
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-10.0, 10.0, shape=(7,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._wind = np.zeros(STEPS + 1)
        self._updraft = np.zeros(STEPS + 1)
        self._next: dict[str, float] = {}
        self.state = np.zeros(5)
        self.action = np.zeros(2)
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
                "options['scenario'] needs 'x0' (m), 'z0' (m), 'wind' (m/s per step) and "
                "'updraft' (m/s per step)"
            )
        self._wind = per_step(scenario["wind"], STEPS + 1)
        self._updraft = per_step(scenario["updraft"], STEPS + 1)
        self.state = np.array([float(scenario["x0"]), float(scenario["z0"]), 0.0, 0.0, 0.0])
        self.action = np.zeros(2)
        self.t = 0
        self._next = {}
        return self._obs(), {"signals": self._signals()}

    def episode_state(self) -> dict[str, np.ndarray]:
        """The episode in flight (the optional resume hook of the scenario-env protocol)."""
        return {
            "state": self.state.copy(),
            "action": self.action.copy(),
            "t": np.array(self.t),
            "wind": self._wind.copy(),
            "updraft": self._updraft.copy(),
            "next": np.array([self._next.get(n, np.nan) for n in ("wind", "updraft")]),
        }

    def restore_episode_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Continue the episode :meth:`episode_state` captured."""
        self.state = np.array(state["state"], dtype=np.float64)
        self.action = np.array(state["action"], dtype=np.float64)
        self.t = int(state["t"])
        self._wind = np.array(state["wind"], dtype=np.float64)
        self._updraft = np.array(state["updraft"], dtype=np.float64)
        pending = np.asarray(state["next"], dtype=np.float64)
        names = ("wind", "updraft")
        self._next = {n: float(v) for n, v in zip(names, pending, strict=True) if not np.isnan(v)}

    def set_next_input(self, inputs: Mapping[str, float]) -> None:
        """Override the wind and/or updraft of the next step only (RARL's adversary)."""
        self._next = {name: float(inputs[name]) for name in ("wind", "updraft") if name in inputs}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Command thrust and pitch for one 0.05 s step in the scenario's wind."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[:2], -1.0, 1.0)
        k = min(self.t, STEPS)
        self._wind[k] = self._next.get("wind", self._wind[k])
        self._updraft[k] = self._next.get("updraft", self._updraft[k])
        self._next = {}
        previous, self.action = self.action, a
        self.state = advance(self.state, a, self._wind[k], self._updraft[k])
        self.t += 1
        x, z = float(self.state[0]), float(self.state[1])
        # Python bools, not numpy's: SB3's check_env and the Gymnasium API ask for bool
        terminated = bool(abs(x) > LOST[0] or abs(z) > LOST[1])
        truncated = bool(self.t >= STEPS)
        distance = min((x / BOX[0]) ** 2 + (z / BOX[1]) ** 2, 1.0)
        reward = 1.0 - 0.5 * distance - 0.025 * float(np.sum((a - previous) ** 2))
        return self._obs(), float(reward), terminated, truncated, {"signals": self._signals()}

    def _obs(self) -> np.ndarray:
        raw = np.concatenate([self.state / OBS_SCALE, self.action])
        return np.clip(raw, -10.0, 10.0).astype(np.float32)

    def _signals(self) -> dict[str, float]:
        k = min(self.t, STEPS)
        x, z, vx, vz, theta = (float(v) for v in self.state)
        return {
            "x": x,
            "z": z,
            "vx": vx,
            "vz": vz,
            "pitch": theta,
            "thrust": thrust(float(self.action[0])),
            "wind": float(self._wind[k]),
            "updraft": float(self._updraft[k]),
        }

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: a 64 x 64 x 3 uint8 frame, the station box grey, the drone black."""
        if self.render_mode != "rgb_array":
            return None
        frame = np.full((64, 64, 3), 255, dtype=np.uint8)
        scale = 10.0  # pixels per metre: the +-1 m x +-0.5 m box is 20 x 10 px, centred
        frame[27, 22:43] = frame[37, 22:43] = 160
        frame[27:38, 22] = frame[27:38, 42] = 160
        x, z, theta = self.state[0], self.state[1], self.state[4]
        r = np.linspace(-4.0, 4.0, 17)
        cols = np.round(32 + x * scale + r * np.cos(theta)).astype(int).clip(0, 63)
        rows = np.round(32 - z * scale + r * np.sin(theta)).astype(int).clip(0, 63)
        frame[rows, cols] = 0
        return frame


def thrust(a_thrust: float) -> float:
    """The collective thrust ``T = m g (1 + 0.8 a_T)`` (N) the action's first value commands."""
    return AIRFRAME["m"] * AIRFRAME["g"] * (1.0 + AIRFRAME["thrust_span"] * a_thrust)


def derivative(
    state: Sequence[float], force: float, command: float, wind: float, updraft: float
) -> tuple[float, float, float, float, float]:
    """The right-hand side of the ODE (module docstring) at ``state = (x, z, v_x, v_z, theta)``."""
    m, g, tau = AIRFRAME["m"], AIRFRAME["g"], AIRFRAME["tau"]
    _, _, vx, vz, theta = state
    rel_x, rel_z = wind - vx, updraft - vz
    drag_x = 0.5 * DRAG["rho"] * DRAG["cda_x"] * abs(rel_x) * rel_x
    drag_z = 0.5 * DRAG["rho"] * DRAG["cda_z"] * abs(rel_z) * rel_z
    return (
        vx,
        vz,
        (force * math.sin(theta) + drag_x) / m,
        (force * math.cos(theta) - m * g + drag_z) / m,
        (command - theta) / tau,
    )


def advance(state: np.ndarray, action: np.ndarray, wind: float, updraft: float) -> np.ndarray:
    """One 0.05 s step of the dynamics: classical RK4 over ``SUBSTEPS`` substeps of 0.01 s.

    The action and the wind are held over the step (zero-order hold). Plain floats, not
    numpy arrays of five: a step is some 80 small operations, and numpy's per-call cost
    would be most of the falsifier's simulation time.
    """
    force = thrust(float(action[0]))
    command = AIRFRAME["max_pitch"] * float(action[1])
    h = DT / SUBSTEPS
    half, sixth = h / 2, h / 6
    s = [float(v) for v in state]
    for _ in range(SUBSTEPS):
        k1 = derivative(s, force, command, wind, updraft)
        k2 = derivative(
            [a + half * b for a, b in zip(s, k1, strict=True)], force, command, wind, updraft
        )
        k3 = derivative(
            [a + half * b for a, b in zip(s, k2, strict=True)], force, command, wind, updraft
        )
        k4 = derivative(
            [a + h * b for a, b in zip(s, k3, strict=True)], force, command, wind, updraft
        )
        s = [
            a + sixth * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
        ]
    return np.array(s)
