"""The episodes in flight of a user-env run's envs, so its checkpoints resume exactly.

A run on a user's scenario env (``env: {id: ...}``) trains on SB3's ``DummyVecEnv`` of
``ScenarioWrapper(Monitor(gymnasium.make(id)))`` copies
(:func:`frarl.training.world.user_vec_env`).
What a checkpoint needs of each copy to continue its episode, beside the agent's part
(:mod:`frarl.training.episode_state`):

- the env's own state, through the scenario env's optional resume hooks ``episode_state()``
  (name -> array) and ``restore_episode_state(state)`` (the pendulum example has them);
- the wrappers' counters: gymnasium's ``TimeLimit`` (steps of the episode),
  ``OrderEnforcing`` (reset done) and ``PassiveEnvChecker`` (first calls checked), SB3's
  ``Monitor`` (the episode's rewards so far, its steps);
- the Generators (:func:`generators`): the env's ``np_random`` and the ScenarioWrapper's,
  saved with the checkpoint's other RNG states.

Copies without the hooks cannot continue an episode: :meth:`VecGymEpisodes.of` gives None,
the checkpoint holds no episode state, and the resumed run starts new episodes (not bit for bit).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from frarl.gym_loop import unwrap_vec_env
from frarl.scenario_env import ScenarioWrapper

#: Per-copy wrapper counters a checkpoint carries: (key, wrapper class, attribute).
COUNTERS = (
    ("time_limit", TimeLimit, "_elapsed_steps"),
    ("reset_done", OrderEnforcing, "_has_reset"),
    ("checked_reset", PassiveEnvChecker, "checked_reset"),
    ("checked_step", PassiveEnvChecker, "checked_step"),
    ("checked_data_reuse", PassiveEnvChecker, "checked_data_reuse"),
    ("monitor.steps", Monitor, "total_steps"),
    ("monitor.needs_reset", Monitor, "needs_reset"),
)


def _copies(env: VecEnv) -> list[gym.Env]:
    """The gymnasium envs under ``env``'s VecEnv wrappers ([] unless a DummyVecEnv)."""
    base = unwrap_vec_env(env)
    return list(base.envs) if isinstance(base, DummyVecEnv) else []


def _chain(env: gym.Env) -> Iterator[gym.Env]:
    """``env``, its wrapped env, and so on down to the unwrapped one."""
    while True:
        yield env
        if not isinstance(env, gym.Wrapper):
            return
        env = env.env


def generators(env: VecEnv) -> dict[str, np.random.Generator]:
    """Every Generator of the copies under ``env``: ``env<i>.np_random``, ``env<i>.scenarios``."""
    gens = {}
    for i, copy in enumerate(_copies(env)):
        gens[f"env{i}.np_random"] = copy.unwrapped.np_random
        for layer in _chain(copy):
            if isinstance(layer, ScenarioWrapper):
                gens[f"env{i}.scenarios"] = layer.generator
    return gens


class VecGymEpisodes:
    """The episode state of a user-env run's copies, as the native VecEnv offers its own.

    Args:
        copies: The wrapped gymnasium envs of the DummyVecEnv.
    """

    def __init__(self, copies: list[gym.Env]) -> None:
        self.copies = copies

    @classmethod
    def of(cls, env: VecEnv) -> VecGymEpisodes | None:
        """The copies under ``env``, or None unless every one offers the resume hooks."""
        copies = _copies(env)
        hooks = ("episode_state", "restore_episode_state")
        if not copies or not all(hasattr(c.unwrapped, h) for c in copies for h in hooks):
            return None
        return cls(copies)

    def episode_state(self) -> dict[str, np.ndarray]:
        """Each copy's env state and wrapper counters, keyed ``<i>.<name>``."""
        arrays: dict[str, np.ndarray] = {}
        for i, copy in enumerate(self.copies):
            state = copy.unwrapped.episode_state()  # type: ignore[attr-defined]
            arrays.update({f"{i}.state.{k}": np.asarray(v) for k, v in state.items()})
            for layer in _chain(copy):
                for key, kind, attribute in COUNTERS:
                    if isinstance(layer, kind):
                        value = getattr(layer, attribute)  # TimeLimit's is None before a reset
                        arrays[f"{i}.{key}"] = np.array(0 if value is None else value)
                if isinstance(layer, Monitor):
                    arrays[f"{i}.monitor.rewards"] = np.array(layer.rewards, dtype=np.float64)
        return arrays

    def restore_episode_state(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Put back what :meth:`episode_state` captured.

        Raises:
            ValueError: If the arrays are of another number of copies.
        """
        found = {key.split(".", 1)[0] for key in arrays}
        if found != {str(i) for i in range(len(self.copies))}:
            raise ValueError(f"saved for copies {sorted(found)}, the run has {len(self.copies)}")
        for i, copy in enumerate(self.copies):
            prefix = f"{i}.state."
            state = {k.removeprefix(prefix): v for k, v in arrays.items() if k.startswith(prefix)}
            copy.unwrapped.restore_episode_state(state)  # type: ignore[attr-defined]
            for layer in _chain(copy):
                for key, kind, attribute in COUNTERS:
                    if isinstance(layer, kind) and f"{i}.{key}" in arrays:
                        setattr(layer, attribute, arrays[f"{i}.{key}"].item())
                if isinstance(layer, Monitor):
                    layer.rewards = [float(r) for r in arrays[f"{i}.monitor.rewards"]]
