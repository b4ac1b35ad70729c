"""RARL for any scenario env: a PPO adversary drives the input signals (Pinto et al. 2017).

The baseline FRARL is compared with, available wherever FRARL is. Two agents: the
protagonist acts in the env and maximises its reward; the adversary's action *is* the input
signal of the search space (one action per input, ``[-1, 1]`` mapped onto the input's bounds,
``0 -> 0`` when the bounds contain 0, as :func:`frarl.actions.action_to_bounds`)
and it maximises ``-r``. Each role trains on its own VecEnv, wrapped in
:class:`InputControlledVecEnv`; the frozen opponent is queried once per batched step. The env
takes the next step's inputs through ``set_next_input({name: float})`` (a gymnasium scenario
env) or ``set_next_inputs({name: (n_envs,)})`` (a batched VecEnv such as the car-following
one). :func:`learn` runs the schedule: protagonist-only training to the first iteration
boundary past ``warmup_steps``, then rounds of ``adversary_iterations`` adversary iterations
(protagonist frozen) followed by ``protagonist_iterations`` protagonist iterations (adversary
frozen). It is the one RARL schedule: ``frarl train``'s car-following RARL (the adversary's
input is the leader's acceleration ``a_lead``) and a user env's run from a config both call it,
and a run continued from its saved models resumes inside its round (:func:`learn`).

    pro = PPO("MlpPolicy", InputControlledVecEnv(make_vec_env(env_id, 4), space, "protagonist"))
    adv = PPO("MlpPolicy", InputControlledVecEnv(make_vec_env(env_id, 4), space, "adversary"))
    frarl.rarl.learn(pro, adv, 200_000, warmup_steps=50_000)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs

from frarl.actions import action_to_bounds
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import SearchSpace

ROLES = ("protagonist", "adversary")


def action_to_input(action: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    """Map adversary actions in [-1, 1] onto an input's bounds (0 -> 0 if 0 is inside)."""
    lo, hi = bounds
    if lo < 0.0 < hi:
        return action_to_bounds(action, bounds)
    u = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return lo + (u + 1.0) / 2.0 * (hi - lo)


class InputControlledVecEnv(VecEnvWrapper):
    """A VecEnv whose input signals are set by the RARL adversary each step.

    ``role="protagonist"``: the actions are the env's own; the frozen ``opponent`` (once set)
    picks the inputs. ``role="adversary"``: the actions are the inputs, the frozen
    ``opponent`` (the protagonist) acts in the env, and rewards are negated.

    Args:
        venv: A VecEnv of scenario envs that accept next-step inputs (module docstring).
        inputs: Input name -> (lo, hi), or a SearchSpace (its ``inputs``' bounds).
        role: ``protagonist`` or ``adversary``.
    """

    def __init__(
        self, venv: VecEnv, inputs: SearchSpace | dict[str, tuple[float, float]], role: str
    ) -> None:
        if role not in ROLES:
            raise ConfigError(f"role must be one of {ROLES}, got {role!r}")
        #: The search space the inputs come from (what :func:`learn` checks), or None.
        self.space = inputs if isinstance(inputs, SearchSpace) else None
        if isinstance(inputs, SearchSpace):
            inputs = {name: signal.bounds for name, signal in inputs.inputs.items()}
        if not inputs:
            raise ConfigError("RARL needs at least one input signal for the adversary")
        self.bounds = dict(inputs)
        action_space = venv.action_space
        if role == "adversary":
            n = len(self.bounds)
            action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        super().__init__(venv, action_space=action_space)
        self.role = role
        self.opponent: Any = None
        self._obs: VecEnvObs | None = None

    def reset(self) -> VecEnvObs:
        """Reset the wrapped env and remember the observation the opponent acts on."""
        self._obs = self.venv.reset()
        return self._obs

    def remember_observation(self, obs: np.ndarray) -> None:
        """Set the observation the opponent acts on next (a resume restoring its episodes)."""
        self._obs = np.array(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Query the frozen opponent once for the batch, set the inputs, step the env."""
        if self._obs is None:
            self.reset()
        other = None
        adversary: np.ndarray | None
        own: np.ndarray | None
        if self.opponent is not None:
            other, _ = self.opponent.predict(self._obs, deterministic=False)
        if self.role == "adversary":
            adversary, own = actions, other
            if own is None:
                raise ConfigError("the adversary's env needs the protagonist as its opponent")
        else:
            adversary, own = other, actions
        if adversary is not None:
            self._set_inputs(np.asarray(adversary).reshape(self.num_envs, -1))
        self.venv.step_async(own)

    def _set_inputs(self, actions: np.ndarray) -> None:
        values = {
            name: action_to_input(actions[:, j], bounds)
            for j, (name, bounds) in enumerate(self.bounds.items())
        }
        base = self.venv
        while isinstance(base, VecEnvWrapper):
            base = base.venv
        if hasattr(base, "set_next_inputs"):  # a batched VecEnv
            base.set_next_inputs(values)
            return
        for i in range(self.num_envs):
            row = {name: float(v[i]) for name, v in values.items()}
            self.venv.env_method("set_next_input", row, indices=[i])

    def step_wait(self) -> Any:
        """The step result; the adversary's reward is the negated protagonist reward."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        return obs, (-rewards if self.role == "adversary" else rewards), dones, infos


def controlled(env: VecEnv) -> InputControlledVecEnv:
    """The :class:`InputControlledVecEnv` inside ``env``'s wrappers."""
    while not isinstance(env, InputControlledVecEnv):
        if not isinstance(env, VecEnvWrapper):
            raise ConfigError("RARL needs envs wrapped in frarl.rarl.InputControlledVecEnv")
        env = env.venv
    return env


def alternation(iteration: int, start: int, protagonist_iterations: int) -> tuple[int, int]:
    """Where protagonist iteration ``iteration`` stands in RARL's schedule.

    Iterations ``0 .. start - 1`` are the warm-up; from ``start`` on, every round is the
    adversary's N_nu iterations followed by N_mu = ``protagonist_iterations`` of the
    protagonist's.

    >>> [alternation(i, 3, 2) for i in (0, 2, 3, 4, 5)]
    [(0, 3), (0, 1), (1, 2), (1, 1), (2, 2)]

    Args:
        iteration: Protagonist PPO iterations done.
        start: The first iteration of the first round (:func:`learn`).
        protagonist_iterations: N_mu.

    Returns:
        The number of adversary rounds that have begun by this iteration, and the protagonist
        iterations left until the next one begins (until the end of the warm-up before it).
    """
    if iteration < start:
        return 0, start - iteration
    since = iteration - start
    return (
        since // protagonist_iterations + 1,
        protagonist_iterations - since % protagonist_iterations,
    )


class _ProtagonistCallbacks(CallbackList):
    """The protagonist's callbacks, plus RARL's own bookkeeping around them.

    It remembers whether a callback stopped training, and puts ``records`` (the last
    adversary round's log keys) into the protagonist's logger when its next ``learn`` starts:
    SB3 configures a model's logger inside ``learn`` (a loaded model has none before), so keys
    recorded between two ``learn`` calls would be lost or fail.
    """

    def __init__(self, callbacks: list[BaseCallback]) -> None:
        super().__init__(callbacks)
        self.stopped = False
        self.records: dict[str, float] = {}

    def _on_training_start(self) -> None:
        for key, value in self.records.items():
            self.logger.record(key, value)
        self.records = {}
        super()._on_training_start()

    def _on_step(self) -> bool:
        go = super()._on_step()
        self.stopped = self.stopped or not go
        return go


def learn(
    protagonist: Any,
    adversary: Any,
    total_timesteps: int,
    *,
    warmup_steps: int = 0,
    protagonist_iterations: int = 10,
    adversary_iterations: int = 1,
    callback: BaseCallback | list[BaseCallback] | None = None,
    space: SearchSpace | Sequence[SearchSpace] | None = None,
    spec: Any = None,
    spec_name: str | None = None,
    env_fn: Callable[[], gym.Env] | None = None,
) -> Any:
    """Train ``protagonist`` against ``adversary`` with RARL's alternation (module docstring).

    The warm-up ends at the first PPO iteration boundary with ``t > warmup_steps`` (Algorithm
    1's test, the same as :class:`frarl.FrarlCallback`'s), so the first round starts after
    iteration ``warmup_steps // (n_steps * n_envs) + 1`` of the protagonist. Until then the
    protagonist's env plays its own inputs; afterwards the frozen adversary sets them.

    The schedule's state is the two models' ``num_timesteps``: the adversary has trained
    ``rounds * adversary_iterations`` iterations once ``rounds`` rounds have begun. So a run
    continued from saved models (``PPO.load`` of both, then ``learn`` with the same
    arguments) resumes inside the round it stopped in, without training the adversary twice;
    pass an adversary that has trained only in this schedule.

    Before step 0 (a protagonist with ``num_timesteps == 0``) the protagonist's env, ``space``
    and ``spec`` are checked as :class:`frarl.FrarlCallback` checks them
    (:func:`frarl.check_scenario_env`, with the protagonist as the policy), so a misfit raises
    before any training. Without a search space (``space`` None and a protagonist env built
    from input bounds alone, as the car-following one is) nothing is checked: the bounds say
    nothing about the scenarios the env reads.

    Args:
        protagonist: An SB3 on-policy model on a ``role="protagonist"`` env.
        adversary: An SB3 on-policy model on a ``role="adversary"`` env.
        total_timesteps: Protagonist environment steps, counted from 0 (not from the
            protagonist's current ``num_timesteps``).
        warmup_steps: Protagonist-only steps first (the inputs follow the env's scenarios).
        protagonist_iterations: N_mu per round (paper: 10).
        adversary_iterations: N_nu per round (paper: 1).
        callback: The protagonist's callback(s). Training stops early, as in SB3, once one
            returns False from ``on_step``.
        space: The search space(s) to check the env against; default: the SearchSpace the
            protagonist's :class:`InputControlledVecEnv` was built from (None if bounds).
        spec: The spec (a :class:`mtlfalsify.Spec` or a ``.mtl`` path) whose signals the env
            must report, or None to skip that check (RARL itself needs no spec).
        spec_name: The spec inside the file when ``spec`` is a path.
        env_fn: Builds one scenario env for the checked closed loop, as for
            :class:`frarl.FrarlCallback` (default: ``gymnasium.make`` of the env's id).

    Returns:
        The protagonist.

    Raises:
        ConfigError: If an iteration count is below 1, ``warmup_steps`` is negative, or a
            model's env is not an :class:`InputControlledVecEnv` of the right role.
        ScenarioEnvError: If the env, the space, the spec and the protagonist do not fit.
    """
    if protagonist_iterations < 1 or adversary_iterations < 1 or warmup_steps < 0:
        raise ConfigError(
            "protagonist_iterations and adversary_iterations must be >= 1, warmup_steps >= 0"
        )
    pro_env, adv_env = controlled(protagonist.get_env()), controlled(adversary.get_env())
    if (pro_env.role, adv_env.role) != ROLES:
        raise ConfigError("learn(protagonist, adversary): their envs have the roles swapped")
    space = pro_env.space if space is None else space
    if space is not None and protagonist.num_timesteps == 0:
        from frarl.env_checker import check_scenario_env

        check_scenario_env(
            protagonist.get_env(),
            space,
            spec,
            model=protagonist,
            env_fn=env_fn,
            spec_name=spec_name,
        )
    adv_env.opponent = protagonist
    rollout = protagonist.n_steps * protagonist.get_env().num_envs
    per_round = adversary_iterations * adversary.n_steps * adversary.get_env().num_envs
    start = warmup_steps // rollout + 1
    watch = _ProtagonistCallbacks(
        callback if isinstance(callback, list) else [] if callback is None else [callback]
    )
    while protagonist.num_timesteps < total_timesteps:
        rounds, chunk = alternation(
            protagonist.num_timesteps // rollout, start, protagonist_iterations
        )
        if adversary.num_timesteps < rounds * per_round:  # the adversary's turn (mu frozen)
            pro_env.opponent = adversary
            adversary.learn(per_round, reset_num_timesteps=False)
            watch.records = _adversary_records(adversary)
        pro_env.opponent = adversary if rounds else None
        steps = min(chunk * rollout, total_timesteps - protagonist.num_timesteps)
        protagonist.learn(steps, callback=watch, reset_num_timesteps=False)
        if watch.stopped:
            break
    return protagonist


def _adversary_records(adversary: Any) -> dict[str, float]:
    """The log keys of an adversary round: its steps and mean episode return (``-r``)."""
    records = {"rarl/adversary_steps": adversary.num_timesteps}
    episodes = [e["r"] for e in adversary.ep_info_buffer or []]
    if episodes:
        records["rarl/adversary_ep_rew_mean"] = float(np.mean(episodes))
    return records
