"""The scenario-env protocol and the wrapper that feeds a counterexample pool to training envs.

A *scenario env* is any gymnasium env that

(a) accepts ``reset(seed=..., options={"scenario": {name: value or array}})``, where the
    scenario is what an :class:`mtlfalsify.SearchSpace` decodes: one float per initial-state
    name and one array per input signal, sampled at the space's times (step k of the env
    applies sample k; the env's step must equal the space's ``dt``), and
(b) reports the spec's signals in ``info["signals"]`` (name -> float) at reset and after
    every step.

Optional, for RARL (:mod:`frarl.rarl`): ``set_next_input({name: float})`` overrides the input
signals of the next step only. Optional, for an exact ``frarl train --resume``
(:mod:`frarl.training.gym_episodes`): ``episode_state() -> {name: array}`` and
``restore_episode_state(state)`` capture and continue the episode in flight.

:class:`ScenarioWrapper` makes a training env draw its next scenarios from a pool: FRARL's
callback calls ``set_scenario_pool(pool, mixing_ratio)`` on every training env (SB3's
``env_method``), and each later ``reset`` plays a pooled scenario with probability
``mixing_ratio`` (the env's own scenario otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from mtlfalsify.errors import ConfigError

#: The training envs' hook that takes a scenario pool (``env_method`` calls it by this name).
POOL_HOOK = "set_scenario_pool"


def scenario_row(pool: Mapping[str, np.ndarray], row: int) -> dict[str, Any]:
    """Scenario ``row`` of a batched pool: floats for ``(N,)`` entries, arrays for ``(N, T)``."""
    return {
        name: float(values[row]) if np.ndim(values) == 1 else np.asarray(values[row])
        for name, values in pool.items()
    }


def pool_size(pool: Mapping[str, np.ndarray]) -> int:
    """Number of scenarios in a batched pool (all entries share the first axis).

    Raises:
        ConfigError: If the entries disagree on it or the pool has no entry.
    """
    sizes = {int(np.shape(values)[0]) for values in pool.values()}
    if len(sizes) != 1:
        raise ConfigError(f"a scenario pool needs entries of one batch size, got {sorted(sizes)}")
    return sizes.pop()


class ScenarioWrapper(gym.Wrapper):
    """A gymnasium wrapper that injects pooled scenarios at reset (FRARL's training side).

    Until :meth:`set_scenario_pool` is called it changes nothing. A ``reset`` that already
    carries ``options["scenario"]`` is passed through unchanged.

    >>> import frarl, gymnasium as gym
    >>> env = ScenarioWrapper(gym.make("frarl/Pendulum-v0"))
    >>> env.set_scenario_pool({"theta0": np.array([0.5]), "gust": np.zeros((1, 101))}, 1.0)
    >>> _, info = env.reset(seed=0)
    >>> round(info["signals"]["theta"], 3)
    0.5
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._pool: dict[str, np.ndarray] | None = None
        self._n = 0
        self._ratio = 0.0
        self._rng = np.random.default_rng()

    @property
    def generator(self) -> np.random.Generator:
        """The Generator that picks pooled scenarios (reseeded by ``reset(seed=...)``)."""
        return self._rng

    def set_scenario_pool(
        self, pool: Mapping[str, np.ndarray] | None, mixing_ratio: float = 1.0
    ) -> None:
        """Play a scenario of ``pool`` at each later reset with probability ``mixing_ratio``.

        Args:
            pool: Batched scenarios (name -> ``(N,)`` or ``(N, T)``), or None to stop.
            mixing_ratio: Probability in [0, 1] that a reset draws from the pool (Algorithm 1:
                1.0 replaces the env's own scenarios).
        """
        if not 0.0 <= mixing_ratio <= 1.0:
            raise ConfigError(f"mixing_ratio must be in [0, 1], got {mixing_ratio}")
        self._pool = None if pool is None else {k: np.asarray(v) for k, v in pool.items()}
        self._n = 0 if self._pool is None else pool_size(self._pool)
        self._ratio = mixing_ratio

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env, with a pooled scenario where one is due (class docstring)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        chosen = dict(options or {})
        due = "scenario" not in chosen and self._n > 0
        if due and self._pool is not None and self._rng.random() < self._ratio:
            chosen["scenario"] = scenario_row(self._pool, int(self._rng.integers(self._n)))
        return self.env.reset(seed=seed, options=chosen or None)
