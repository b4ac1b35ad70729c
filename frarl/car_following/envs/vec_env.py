"""A native Stable-Baselines3 VecEnv: n_envs car-following pairs in one batched simulator.

Unlike ``DummyVecEnv`` over n Python envs, a step is a handful of numpy operations on arrays
of length n_envs. It follows SB3's conventions (``stable_baselines3/common/vec_env/
dummy_vec_env.py``): finished envs are reset inside ``step_wait``, the observation returned
for them is the first of the new episode, the last one is in
``infos[i]["terminal_observation"]``, and ``infos[i]["TimeLimit.truncated"]`` is True when the
episode was truncated (lane end or step limit) rather than terminated. Wrap it in SB3's
``VecMonitor`` for episode statistics.

>>> from frarl.car_following.scenarios import random_scenarios
>>> venv = CarFollowingVecEnv(4, "ba", random_scenarios(8, seed=0), seed=0)
>>> venv.reset().shape
(4, 5)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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

from frarl.car_following.envs.car_following import (
    TERMINAL,
    action_space,
    default_scenarios,
    observation_space,
)
from frarl.car_following.envs.closed_loop import ClosedLoopSystem
from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    CarFollowingBatch,
    CarFollowingParams,
    Outcome,
    action_to_accel,
)
from frarl.car_following.envs.monitoring import DENSE_SPEC, EpisodeMonitor
from frarl.car_following.envs.rewards import check_system, training_reward
from frarl.car_following.envs.rollout import Policy
from frarl.car_following.scenarios.adversarial import scenarios_from_values
from frarl.car_following.scenarios.base import MixtureSource, ScenarioSet, ScenarioSource


class CarFollowingVecEnv(VecEnv):
    """``n_envs`` BA or ACC environments stepped together (same physics as ``CarFollowingEnv``).

    Args:
        n_envs: Number of environments.
        system: ``"ba"`` or ``"acc"``.
        scenarios: Where new episodes' scenarios come from (a ScenarioSet, a MixtureSource of a
            training split and an adversarial pool, ...); None = the synthetic training split.
        seed: Seed of the generator that draws scenarios and sampled initial gaps.
        params: World constants.
        monitor_specs: Put each shipped spec's current robustness in ``infos[i]["robustness"]``
            (online monitors, one set per env since envs restart apart:
            :mod:`frarl.car_following.envs.monitoring`). Not part of :meth:`episode_state`: after a
            restore the monitors go on from where they were.
        safe_distance_weight: w of the dense reward term ``w * (rho_t - rho_{t-1})`` of the
            safe-distance robustness (default 0: none).
        action_rate_weight: w of the smoothness term
            :func:`~frarl.car_following.envs.rewards.action_rate_term` (default 0: none).
        keep_up_bonus: b of the keep-up bonus :func:`~frarl.car_following.envs.rewards.keep_up_term`
            (default 0: none).
    """

    def __init__(
        self,
        n_envs: int,
        system: str = "ba",
        scenarios: ScenarioSource | None = None,
        seed: int | None = None,
        params: CarFollowingParams = DEFAULT_PARAMS,
        monitor_specs: bool = False,
        safe_distance_weight: float = 0.0,
        action_rate_weight: float = 0.0,
        keep_up_bonus: float = 0.0,
    ) -> None:
        self.system = check_system(system)
        self.params = params
        self.action_rate_weight = float(action_rate_weight)
        self.keep_up_bonus = float(keep_up_bonus)
        # online monitors of the shipped specs (issue 13), one set per env: envs restart apart
        self.safe_distance_weight = float(safe_distance_weight)
        wanted = monitor_specs or self.safe_distance_weight != 0.0
        specs = None if monitor_specs else (DENSE_SPEC,)  # the dense term needs only its own
        self._monitor = EpisodeMonitor(self.system, n_envs, params.dt, specs) if wanted else None
        self.render_mode = None  # read by VecEnv.__init__ through get_attr
        self._sim = CarFollowingBatch(n_envs, params)
        super().__init__(n_envs, observation_space(), action_space())
        self._scenarios = scenarios
        self._base_scenarios = scenarios  # what set_scenario_pool mixes its pool with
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

    #: The simulator's per-env arrays that make up the state of the episodes in flight.
    EPISODE_ARRAYS = (
        "s_ego",
        "v_ego",
        "a_ego",
        "s_lead",
        "v_lead",
        "a_lead",
        "t",
        "horizon",
        "_accel_by_step",
    )

    def episode_state(self) -> dict[str, np.ndarray]:
        """Copies of the arrays that define every env's episode in flight (for checkpoints).

        With :meth:`restore_episode_state` and the Generator's state (:attr:`rng`), a resumed
        env continues each episode exactly where it was, step for step.
        """
        sim = self._sim
        state = {name: np.array(getattr(sim, name)) for name in self.EPISODE_ARRAYS}
        state["actions"] = np.array(self._actions)
        return state

    def restore_episode_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Put back what :meth:`episode_state` returned (shapes and kinds of dtype are checked).

        Raises:
            ValueError: If an array is missing, or its shape or kind (float, int) differs from
                this env's.
        """
        sim = self._sim
        current = self.episode_state()
        for name, now in current.items():
            saved = np.asarray(state[name]) if name in state else None
            if saved is None or saved.shape != now.shape or saved.dtype.kind != now.dtype.kind:
                raise ValueError(f"episode state {name!r} does not fit this env")
        for name in self.EPISODE_ARRAYS:
            setattr(sim, name, np.array(state[name], dtype=current[name].dtype))
        self._actions = np.array(state["actions"])

    def set_scenario_pool(
        self, pool: Mapping[str, np.ndarray] | None, mixing_ratio: float = 1.0
    ) -> None:
        """Draw later episodes from a counterexample pool with probability ``mixing_ratio``.

        The FRARL hook (:class:`frarl.FrarlCallback` calls it through ``env_method``): ``pool``
        holds what the search space decodes (``gap_offset``/``gap0``, ``v_lead0``, ``a_lead``,
        batched), turned into scenarios by
        :func:`~frarl.car_following.scenarios.adversarial.scenarios_from_values`; the other episodes
        come from the scenarios this env was built with. An empty pool (None) or a ratio of 0
        restores those.
        """
        base = self._base_scenarios if self._base_scenarios is not None else default_scenarios()
        if pool is None or mixing_ratio == 0.0:
            self._scenarios = base
            return
        pooled = scenarios_from_values(pool, self.params)
        pooled.name = "pool"
        if mixing_ratio == 1.0:
            self._scenarios = pooled
        else:
            self._scenarios = MixtureSource([base, pooled], [1.0 - mixing_ratio, mixing_ratio])

    def closed_loop_system(self, policy: Policy) -> ClosedLoopSystem:
        """The batched closed loop of ``policy`` in this world (what FRARL falsifies).

        Differentiable for an SB3 actor-critic's mean action
        (:func:`frarl.car_following.envs.differentiable.closed_loop`:
        ``falsification.method: gradient``).
        """
        if getattr(policy, "actor_critic", None) is not None:  # torch is there: SB3 made it
            from frarl.car_following.envs.differentiable import closed_loop

            return closed_loop(self.system, policy, self.params)
        return ClosedLoopSystem(self.system, policy, self.params)

    def set_next_inputs(self, inputs: Mapping[str, np.ndarray]) -> None:
        """Override the input signals of the next step, ``{"a_lead": (n_envs,)}`` (RARL).

        The batched simulator applies ``lead_accel[row, t]`` at step t, so writing that column
        just before the step hands the leader's control to the caller for this step only;
        values are clipped to the leader's bounds.
        """
        sim = self._sim
        lo, hi = sim.params.lead_accel_bounds
        column = np.minimum(sim.t, sim.params.max_steps - 1)
        accel = np.asarray(inputs["a_lead"], dtype=np.float64).reshape(-1)
        sim.lead_accel[np.arange(sim.n), column] = np.clip(accel, lo, hi)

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
        given = [i for i, o in enumerate(self._options) if o and "scenario" in o]
        if given:  # reset options {"scenario": {...}} (the scenario-env protocol) win
            batch = ScenarioSet.concatenate(
                [scenarios_from_values(self._options[i]["scenario"], self.params) for i in given]
            )
            self._sim.reset(
                batch.gap0,
                batch.v_lead0,
                batch.v_ego0,
                np.asarray(batch.lead_accel, dtype=np.float64),
                rows=np.array(given),
                rng=self._rng,
            )
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{"signals": signals} for signals in self._signal_rows()]
        if self._monitor is not None:
            every = np.arange(self.num_envs)
            self._monitor.restart(every)
            self._monitor.update(self._sim.signals())
            for i, info in enumerate(self.reset_infos):
                info["robustness"] = self._monitor.values(i)
        return self._sim.observe()

    def _signal_rows(self) -> list[dict[str, float]]:
        """The current sample of every signal, one ``{name: float}`` per env (protocol)."""
        columns = {name: values.tolist() for name, values in self._sim.signals().items()}
        return [{name: col[i] for name, col in columns.items()} for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (n_envs, 1) in [-1, 1] for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all envs, auto-resetting the finished ones (SB3 conventions, module docstring)."""
        sim = self._sim
        accel = action_to_accel(self._actions.reshape(self.num_envs), self.params.ego_accel_bounds)
        a_before = sim.a_ego.copy()
        outcome = sim.step(accel)
        failed = np.isin(outcome, TERMINAL)
        rewards = training_reward(
            self.system,
            failed,
            a_before,
            sim,
            self.params.ego_accel_bounds,
            action_rate_weight=self.action_rate_weight,
            keep_up_bonus=self.keep_up_bonus,
        )
        dones = outcome != Outcome.RUNNING
        obs = sim.observe()
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": False, "signals": signals} for signals in self._signal_rows()
        ]
        done_rows = np.flatnonzero(dones)
        for i in done_rows:
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = not failed[i]
            infos[i]["outcome"] = Outcome(int(outcome[i])).name.lower()
        monitor = self._monitor
        if monitor is not None:  # the sample ending an episode belongs to it
            before = monitor.dense_value()
            monitor.update(sim.signals())
            monitor.finish(done_rows)
            rewards = rewards + monitor.dense_term(before, self.safe_distance_weight)
            for i, info in enumerate(infos):
                info["robustness"] = monitor.values(i)
        if done_rows.size:
            self._start(done_rows)
            obs = sim.observe()
            if monitor is not None:
                monitor.restart(done_rows)
                monitor.update(sim.signals(), done_rows)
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
