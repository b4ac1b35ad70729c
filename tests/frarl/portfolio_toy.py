"""A toy scenario env with a planted weakness in one corner, and a falsifier that looks there.

The env's one signal is ``corner = min(a, b)`` of its scenario's two initial values in [0, 1]
(0 where ``max(a, b) >= 0.999``, so the vertex itself, which falsify's corner phase simulates
first, is safe); the spec ``G (corner < 0.99)`` fails only next to the corner, 0.99 < a, b <
0.999 (0.008 % of the box), which uniform sampling and cross-entropy with a budget of 20
simulations miss. :class:`Corner`
samples only [0.995, 1]^d: it finds the corner at once. It is registered only inside a test
(``monkeypatch.setitem(BUILTIN_FALSIFIERS, "corner", Corner)``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import frarl
from mtlfalsify import parse
from mtlfalsify.falsify import SearchSpace
from mtlfalsify.falsify.base import Falsifier, check_told

SPEC = parse("G (corner < 0.99)")
SAFE_SPEC = parse("G (corner < 2)")  # no scenario of the box violates it
SPACE = SearchSpace(initial={"a": (0.0, 1.0), "b": (0.0, 1.0)}, inputs={}, horizon=0.5, dt=0.1)
STEPS = 32  # per rollout (one env)


class CornerEnv(gym.Env):
    """Two scenario values a, b held for 5 steps of 0.1 s; the action does nothing."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    dt = 0.1

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        scenario = (options or {}).get("scenario") or {
            "a": self.np_random.random(),
            "b": self.np_random.random(),
        }
        self.a, self.b, self.t = float(scenario["a"]), float(scenario["b"]), 0
        return self._obs(), {"signals": self._signals()}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, False, self.t >= 5, {"signals": self._signals()}

    def _obs(self):
        return np.array([self.a, self.b], dtype=np.float32)

    def _signals(self):
        return {"corner": min(self.a, self.b) if max(self.a, self.b) < 0.999 else 0.0}


class Corner(Falsifier):
    """Samples the corner [0.995, 1]^d only (a falsifier that knows where to look)."""

    name = "corner"

    def __init__(self, *, samples: int = 10, seed=0) -> None:
        super().__init__(seed=seed)
        self.samples = samples

    @property
    def batch_size(self) -> int:
        return self.samples

    def _start(self) -> None:
        pass

    def ask(self, n: int):
        return 0.995 + 0.005 * self.rng.random((n, self.dim))

    def tell(self, points, robustness) -> None:
        check_told(points, robustness, self.dim)


def corner_model() -> PPO:
    """A tiny PPO on the toy env (one env, 32 steps per rollout)."""
    venv = make_vec_env(CornerEnv, n_envs=1, seed=0, wrapper_class=frarl.ScenarioWrapper)
    return PPO(
        "MlpPolicy",
        venv,
        n_steps=STEPS,
        batch_size=STEPS,
        n_epochs=1,
        policy_kwargs={"net_arch": [8]},
        seed=0,
    )


#: Rounds cheap enough for a test: one run of 20 simulations per falsifier.
CHEAP = {"n_scenarios": 2, "budget": 20, "max_runs": 1, "every_iterations": 1}


def corner_callback(method, spec=SPEC, **kwargs) -> frarl.FrarlCallback:
    """The FRARL callback on the toy env (a round at every rollout boundary)."""
    return frarl.FrarlCallback(spec, SPACE, method=method, env_fn=CornerEnv, **{**CHEAP, **kwargs})
