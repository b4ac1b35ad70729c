"""A native Stable-Baselines3 VecEnv: n_envs car-following pairs in one batched simulator.

Unlike ``DummyVecEnv`` over n Python envs, a step is a handful of numpy operations on arrays
of length n_envs. It follows SB3's conventions (``stable_baselines3/common/vec_env/
dummy_vec_env.py``): finished envs are reset inside ``step_wait``, the observation returned
for them is the first of the new episode, the last one is in
``infos[i]["terminal_observation"]``, and ``infos[i]["TimeLimit.truncated"]`` is True when the
episode was truncated (lane end or step limit) rather than terminated. Wrap it in SB3's
``VecMonitor`` for episode statistics.

>>> from frarl.scenarios import random_scenarios
>>> venv = CarFollowingVecEnv(4, "ba", random_scenarios(8, seed=0), seed=0)
>>> venv.reset().shape
(4, 5)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from frarl.envs.car_following import TERMINAL, action_space, default_scenarios, observation_space
from frarl.envs.dynamics import (
    DEFAULT_PARAMS,
    CarFollowingBatch,
    CarFollowingParams,
    Outcome,
    action_to_accel,
)
from frarl.envs.rewards import check_system, step_reward
from frarl.scenarios.base import ScenarioSource


class CarFollowingVecEnv(VecEnv):
    """``n_envs`` BA or ACC environments stepped together (same physics as ``CarFollowingEnv``).

    Args:
        n_envs: Number of environments.
        system: ``"ba"`` or ``"acc"``.
        scenarios: Where new episodes' scenarios come from (a ScenarioSet, a MixtureSource of a
            training split and an adversarial pool, ...); None = the synthetic training split.
        seed: Seed of the generator that draws scenarios and sampled initial gaps.
        params: World constants.
    """

    def __init__(
        self,
        n_envs: int,
        system: str = "ba",
        scenarios: ScenarioSource | None = None,
        seed: int | None = None,
        params: CarFollowingParams = DEFAULT_PARAMS,
    ) -> None:
        self.system = check_system(system)
        self.params = params
        self.render_mode = None  # read by VecEnv.__init__ through get_attr
        self._sim = CarFollowingBatch(n_envs, params)
        super().__init__(n_envs, observation_space(), action_space())
        self._scenarios = scenarios
        self._rng = np.random.default_rng(seed)
        self._actions = np.zeros((n_envs, 1), dtype=np.float32)

    @property
    def scenarios(self) -> ScenarioSource:
        """The scenario source new episodes draw from."""
        if self._scenarios is None:
            self._scenarios = default_scenarios()
        return self._scenarios

    @property
    def simulator(self) -> CarFollowingBatch:
        """The batched simulator (e.g. for ``set_next_lead_accel`` by an online adversary)."""
        return self._sim

    @property
    def rng(self) -> np.random.Generator:
        """The generator that draws scenarios and sampled gaps (checkpoint it to resume)."""
        return self._rng

    @rng.setter
    def rng(self, generator: np.random.Generator) -> None:
        self._rng = generator

    def set_scenario_source(self, source: ScenarioSource) -> None:
        """Draw the scenarios of every episode that starts from now on from ``source``."""
        self._scenarios = source

    def _start(self, rows: NDArray[np.int64]) -> None:
        batch = self.scenarios.sample(int(rows.size), self._rng)
        self._sim.reset(
            batch.gap0,
            batch.v_lead0,
            batch.v_ego0,
            np.asarray(batch.lead_accel, dtype=np.float64),
            rows=rows,
            rng=self._rng,
        )

    def reset(self) -> VecEnvObs:
        """Start a new episode in every env (reseeding first if ``seed()`` was called)."""
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng(self._seeds[0])
        self._start(np.arange(self.num_envs))
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._sim.observe()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (n_envs, 1) in [-1, 1] for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all envs, auto-resetting the finished ones (SB3 conventions, module docstring)."""
        sim = self._sim
        accel = action_to_accel(self._actions.reshape(self.num_envs), self.params.ego_accel_bounds)
        outcome = sim.step(accel)
        failed = np.isin(outcome, TERMINAL)
        rewards = step_reward(self.system, failed, sim.gap, sim.s_safe, sim.v_ego, sim.v_lead)
        dones = outcome != Outcome.RUNNING
        obs = sim.observe()
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        done_rows = np.flatnonzero(dones)
        for i in done_rows:
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = not failed[i]
            infos[i]["outcome"] = Outcome(int(outcome[i])).name.lower()
        if done_rows.size:
            self._start(done_rows)
            obs = sim.observe()
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release (no subprocesses)."""

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of this (shared) environment, once per requested index."""
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute; all envs share one object, so it applies to every index."""
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a method of the shared environment once and return its result per index."""
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """No gymnasium wrappers are involved."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No image rendering."""
        return [None for _ in range(self.num_envs)]
