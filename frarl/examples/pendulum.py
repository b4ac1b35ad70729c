"""A gusty inverted pendulum: FRARL's second worked example (a scenario env, not a car).

A pendulum of mass 1 kg and length 1 m (g = 10 m/s^2) starts near upright; the agent applies a
torque ``u * max_torque``; a disturbance torque ``gust(t)`` pushes it. The scenario is what
:func:`search_space` decodes: the initial angle ``theta0`` and the gust signal, one sample per
0.05 s step over 5 s. Dynamics (semi-implicit Euler, ``theta`` from upright)::

    omega' = (g / l) sin(theta) + (torque + gust) / (m l^2) - damping * omega

Reward per step: ``1 - theta^2 - 0.1 omega^2 - 0.001 u^2 - rate_penalty (u - u_prev)^2``
(``u_prev`` the previous step's command, observed); the episode terminates when
``|theta| > 1`` rad (fallen) and truncates after 100 steps. ``frarl/Pendulum-v0`` has
``rate_penalty = 0``; ``frarl/SmoothPendulum-v0`` prices command changes with the quadrotor's
weight (0.025), so that a bang-bang policy chattering at rest pays less than a smooth one.
Without a scenario, ``reset`` draws a *naturalistic* one: ``theta0 ~ U(-0.1, 0.1)`` and a
gentle gust (a sum of two slow sinusoids, amplitude at most ``mild_gust``);
:func:`held_out_scenarios` adds rare strong gust pulses, the test set of the comparison in
``docs/frarl_library.md``.

The spec (``pendulum.mtl``): ``G (abs(theta) < 0.5)``.

>>> env = GustyPendulumEnv()
>>> obs, info = env.reset(seed=0, options={"scenario": {"theta0": 0.2, "gust": np.zeros(101)}})
>>> info["signals"]["theta"], obs.shape
(0.2, (3,))
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from frarl.examples.disturbances import free_switching_steps
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import InputSignal, SearchSpace

DT = 0.05
STEPS = 100
FALLEN = 1.0
SPEC_PATH = Path(__file__).with_name("pendulum.mtl")
CONFIG_PATH = Path(__file__).with_name("pendulum.yaml")


def search_space(
    gust_bound: float = 4.5,
    control_points: int = 6,
    theta_bound: float = 0.1,
    interpolation: str = "pchip",
) -> SearchSpace:
    """The falsifier's space: ``theta0`` in +-theta_bound, the gust in +-gust_bound (pchip)."""
    return SearchSpace(
        initial={"theta0": (-theta_bound, theta_bound)},
        inputs={"gust": InputSignal((-gust_bound, gust_bound), control_points, interpolation)},
        horizon=STEPS * DT,
        dt=DT,
    )


def adversary_spaces() -> list[SearchSpace]:
    """The spaces a FRARL adversary attacks in turn, all in :func:`search_space`'s box.

    :func:`search_space` (pchip), the same knots as equal steps, and steps with their switch
    times searched too (12 segments, each at least 5/48 s): the three families of the other
    two domains. FRARL's pendulum policies trained on pchip alone fell to step gusts that
    PPO's held (docs/frarl_domains.md, "Scenario families no training saw").
    """
    box = search_space()
    return [box, search_space(interpolation="constant"), free_switching_steps(box)]


def _mild_gust(rng: np.random.Generator, amplitude: float) -> np.ndarray:
    t = np.arange(STEPS + 1) * DT
    a = rng.uniform(0.0, amplitude, size=2) / 2.0
    f = rng.uniform(0.1, 0.5, size=2)
    phase = rng.uniform(0.0, 2 * np.pi, size=2)
    return (a[:, None] * np.sin(2 * np.pi * f[:, None] * t + phase[:, None])).sum(axis=0)


def held_out_scenarios(
    n: int,
    seed: int = 0,
    *,
    mild_gust: float = 1.0,
    strong_gust: float = 4.5,
    p_strong: float = 0.3,
) -> dict[str, np.ndarray]:
    """A held-out test set: naturalistic gusts, a fraction ``p_strong`` with a strong pulse.

    A pulse is a constant push of ``U(0.5, 1) * strong_gust`` (random sign) lasting 0.5-1.5 s.
    """
    rng = np.random.default_rng(seed)
    theta0 = rng.uniform(-0.1, 0.1, size=n)
    gust = np.stack([_mild_gust(rng, mild_gust) for _ in range(n)])
    for i in np.flatnonzero(rng.random(n) < p_strong):
        start = int(rng.integers(0, STEPS - 30))
        length = int(rng.integers(10, 31))
        push = rng.uniform(0.5, 1.0) * strong_gust * rng.choice([-1.0, 1.0])
        gust[i, start : start + length] = np.clip(gust[i, start : start + length] + push,
                                                  -strong_gust, strong_gust)  # fmt: skip
    return {"theta0": theta0, "gust": gust}


class GustyPendulumEnv(gym.Env):
    """The gusty inverted pendulum (module docstring), a scenario env for FRARL.

    Args:
        max_torque: Torque at ``u = 1``, N m.
        damping: Viscous damping, 1/s.
        mild_gust: Amplitude bound of the naturalistic gusts drawn when no scenario is given.
        rate_penalty: Weight of the squared change of the command ``u`` in the reward.
        render_mode: None or ``"rgb_array"`` (a 64 x 64 frame of the rod, black on white).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 -- gymnasium
    #: Seconds per step (as gymnasium's classic-control envs say it): the search space's dt.
    dt = DT

    def __init__(
        self,
        max_torque: float = 6.0,
        damping: float = 0.1,
        mild_gust: float = 1.0,
        rate_penalty: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unknown render_mode '{render_mode}' (known: rgb_array)")
        if not (isinstance(rate_penalty, int | float) and 0.0 <= rate_penalty < np.inf):
            raise ConfigError(f"rate_penalty must be a finite number >= 0, got {rate_penalty!r}")
        self.render_mode = render_mode
        self.max_torque, self.damping, self.mild_gust = max_torque, damping, mild_gust
        self.rate_penalty = rate_penalty
        high = np.array([np.pi, 10.0, 10.0], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._gust = np.zeros(STEPS + 1)
        self._next_gust: float | None = None
        self.theta = self.omega = self.torque = 0.0
        self.t = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start from ``options["scenario"]`` (``theta0``, ``gust``) or a naturalistic one."""
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario")
        if scenario is None:
            scenario = {
                "theta0": self.np_random.uniform(-0.1, 0.1),
                "gust": _mild_gust(self.np_random, self.mild_gust),
            }
        if not isinstance(scenario, Mapping) or not {"theta0", "gust"} <= set(scenario):
            raise ConfigError("options['scenario'] needs 'theta0' (rad) and 'gust' (N m per step)")
        gust = np.asarray(scenario["gust"], dtype=np.float64).reshape(-1)
        self._gust = np.pad(gust[: STEPS + 1], (0, max(0, STEPS + 1 - gust.size)), mode="edge")
        self.theta, self.omega, self.torque, self.t = float(scenario["theta0"]), 0.0, 0.0, 0
        self._next_gust = None
        return self._obs(), {"signals": self._signals()}

    def episode_state(self) -> dict[str, np.ndarray]:
        """The episode in flight (the optional resume hook of the scenario-env protocol)."""
        return {
            "theta": np.array(self.theta),
            "omega": np.array(self.omega),
            "torque": np.array(self.torque),
            "t": np.array(self.t),
            "gust": self._gust.copy(),
            "next_gust": np.array(np.nan if self._next_gust is None else self._next_gust),
        }

    def restore_episode_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Continue the episode :meth:`episode_state` captured."""
        self.theta, self.omega = float(state["theta"]), float(state["omega"])
        self.torque, self.t = float(state["torque"]), int(state["t"])
        self._gust = np.array(state["gust"], dtype=np.float64)
        next_gust = float(state["next_gust"])
        self._next_gust = None if np.isnan(next_gust) else next_gust

    def set_next_input(self, inputs: Mapping[str, float]) -> None:
        """Override the gust of the next step only (RARL's adversary, :mod:`frarl.rarl`)."""
        self._next_gust = float(inputs["gust"])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the torque for one 0.05 s step under the scenario's gust."""
        u = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        gust = self._gust[self.t] if self._next_gust is None else self._next_gust
        self._gust[self.t] = gust
        self._next_gust = None
        change = u - self.torque / self.max_torque
        self.torque = u * self.max_torque
        accel = 10.0 * np.sin(self.theta) + self.torque + gust - self.damping * self.omega
        self.omega += DT * accel
        self.theta += DT * self.omega
        self.t += 1
        # Python bools, not numpy's: SB3's check_env and the Gymnasium API ask for bool
        terminated = bool(abs(self.theta) > FALLEN)
        truncated = bool(self.t >= STEPS)
        reward = 1.0 - self.theta**2 - 0.1 * self.omega**2 - 0.001 * u**2
        reward -= self.rate_penalty * change**2
        return self._obs(), float(reward), terminated, truncated, {"signals": self._signals()}

    def _obs(self) -> np.ndarray:
        return np.array([self.theta, self.omega, self.torque / self.max_torque], dtype=np.float32)

    def _signals(self) -> dict[str, float]:
        return {
            "theta": self.theta,
            "omega": self.omega,
            "gust": float(self._gust[min(self.t, STEPS)]),
            "torque": self.torque,
        }

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: a 64 x 64 x 3 uint8 frame, the rod from the pivot at the centre."""
        if self.render_mode != "rgb_array":
            return None
        frame = np.full((64, 64, 3), 255, dtype=np.uint8)
        r = np.linspace(0.0, 28.0, 57)
        x = np.round(32 + r * np.sin(self.theta)).astype(int).clip(0, 63)
        y = np.round(32 - r * np.cos(self.theta)).astype(int).clip(0, 63)
        frame[y, x] = 0
        return frame
