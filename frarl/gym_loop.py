"""The closed loop "policy + scenario env" as an ``mtlfalsify`` System, for any gymnasium env.

FRARL falsifies the *current deterministic policy* in closed loop (the paper's black box
Sigma), acting as it acts in training. :func:`model_closed_loop` builds that loop for a
trained SB3 model:

- **what the policy sees**: every SB3 VecEnv wrapper between the env and the policy
  transforms the raw observations the same way in the loop (:func:`observation_stages`):
  ``VecNormalize`` with its statistics frozen at the time the loop is built,
  ``VecFrameStack`` per simulated episode, ``VecTransposeImage``, ``VecExtractDictObs``; the
  wrappers that leave observations alone (``VecMonitor``, ``VecCheckNan``,
  ``VecVideoRecorder``, :class:`frarl.rarl.InputControlledVecEnv`) are skipped, and any other
  wrapper is refused unless it says what it does (``closed_loop_observation(obs)``);
- **how it acts** (:func:`model_policy`): the mean action of a Gaussian actor-critic on Box
  observations (:func:`frarl.policy.deterministic_policy`), ``predict(obs,
  deterministic=True)`` for any other policy (Dict observations go through the policy's own
  preprocessing), and for a recurrent policy (sb3-contrib's ``RecurrentPPO``) ``predict`` with
  its LSTM state carried through each simulated episode from ``episode_start``.

:func:`closed_loop_of` picks the simulator: an env that offers a batched simulation
(``closed_loop_system(policy)`` on the VecEnv or on its first env, as the car-following envs
do) is used as it is; any other scenario env is driven by :class:`GymClosedLoop`, B copies
stepped in lockstep with one batched policy call per step. The policy's torch work runs on
one thread while a loop simulates (:func:`torch_threads`: tiny batched forward passes are
slowest with torch's default thread count, ``benchmarks/frarl_threads.py``).
"""

from __future__ import annotations

import copy
import operator
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any, cast

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import (
    VecCheckNan,
    VecEnv,
    VecEnvWrapper,
    VecExtractDictObs,
    VecFrameStack,
    VecMonitor,
    VecNormalize,
    VecTransposeImage,
    VecVideoRecorder,
)

from frarl.scenario_env import scenario_row
from mtlfalsify.errors import ConfigError
from mtlfalsify.trace import Trace

FloatArray = NDArray[np.float64]
Policy = Callable[[Any], np.ndarray]
Obs = Any  # an array (B, ...) or, for a Dict space, {key: (B, ...)}

#: Torch threads of the policy's forward passes while a closed loop simulates.
POLICY_THREADS = 1


@contextmanager
def torch_threads(n: int | None = None) -> Iterator[None]:
    """Run the body with ``torch.set_num_threads(n)``, restoring the caller's count after.

    ``n`` defaults to :data:`POLICY_THREADS`. A closed loop calls the policy once per step on
    at most a population of observations; with torch's default (a thread per core) such a
    small forward pass spends its time synchronising threads: 4.2 ms against 0.09 ms on one
    thread for 50 observations through SB3's default MLP on a loaded 2-core machine
    (``benchmarks/frarl_threads.py`` times whole FRARL runs). Does nothing when torch has not
    been imported (a hand-written numpy policy).
    """
    n = POLICY_THREADS if n is None else n
    torch = sys.modules.get("torch")
    before = None if torch is None else torch.get_num_threads()
    if torch is not None and before != n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch is not None and before != n:
            torch.set_num_threads(before)


def stack_observations(observations: list[Any]) -> Obs:
    """One batch of single-env observations: arrays stacked, Dict observations key by key."""
    if isinstance(observations[0], Mapping):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack(observations)


def select_rows(obs: Obs, rows: np.ndarray) -> Obs:
    """Rows ``rows`` of a batched observation (each key's rows for a Dict one)."""
    if isinstance(obs, Mapping):
        return {k: v[rows] for k, v in obs.items()}
    return obs[rows]


class GymClosedLoop:
    """A scenario env and a policy as a batched System (signals from ``info["signals"]``).

    Candidate b resets copy b with ``options={"scenario": candidate b}`` (and ``seed``, so a
    stochastic env replays the same episode for the same candidate); sample k of the trace is
    the info after step k. After an episode ends every signal holds its last value.
    ``returns`` holds each candidate's sum of rewards over the last :meth:`simulate`.

    A plain policy is called on the copies still running; an :class:`EpisodePolicy` (frame
    stacks, recurrent state) is told the episodes start and is called on every copy each step
    (the finished ones with their last observation; their actions are not used).

    Args:
        make_env: Builds one scenario env (called once per copy, copies are reused).
        policy: Batched ``obs (B, ...) -> actions (B, ...)``, or an :class:`EpisodePolicy`.
        seed: Seed of every reset.
    """

    def __init__(self, make_env: Callable[[], gym.Env], policy: Policy, *, seed: int = 0) -> None:
        self.make_env, self.policy, self.seed = make_env, policy, seed
        self._envs: list[gym.Env] = []
        self.returns: FloatArray = np.zeros(0)

    def simulate(
        self, x0: Mapping[str, FloatArray], inputs: Mapping[str, FloatArray], times: FloatArray
    ) -> Trace:
        """Simulate B closed loops over ``times`` (T samples: reset + T - 1 steps)."""
        pool = {**x0, **inputs}
        b = int(np.shape(next(iter(pool.values())))[0])
        while len(self._envs) < b:
            self._envs.append(self.make_env())
        obs, rows = [], []
        for i, env in enumerate(self._envs[:b]):
            o, info = env.reset(seed=self.seed, options={"scenario": scenario_row(pool, i)})
            obs.append(o)
            rows.append([_signals(info)])
        episodic = isinstance(self.policy, EpisodePolicy)
        if episodic:
            cast(EpisodePolicy, self.policy).start(b)
        alive = np.ones(b, dtype=bool)
        self.returns = np.zeros(b)
        with torch_threads():
            self._run(obs, rows, alive, len(times) - 1, episodic)
        names = list(rows[0][0])
        t = len(times)
        signals = {}
        for name in names:
            values = np.empty((b, t))
            for i, row in enumerate(rows):
                column = [sample[name] for sample in row[:t]]
                values[i, : len(column)] = column
                values[i, len(column) :] = column[-1]
            signals[name] = values
        return Trace(np.asarray(times, dtype=np.float64), signals)

    def _run(
        self, obs: list[Any], rows: list[list[dict[str, float]]], alive: np.ndarray, steps: int,
        episodic: bool,
    ) -> None:  # fmt: skip
        """Step the copies in lockstep, one batched policy call per step, until all stop."""
        for _ in range(steps):
            live = np.flatnonzero(alive)
            if live.size == 0:
                break
            if episodic:
                actions = np.asarray(self.policy(stack_observations(obs)))[live]
            else:
                actions = np.asarray(self.policy(stack_observations([obs[i] for i in live])))
            for j, i in enumerate(live):
                o, reward, terminated, truncated, info = self._envs[i].step(actions[j])
                obs[i] = o
                self.returns[i] += float(reward)
                rows[i].append(_signals(info))
                alive[i] = not (terminated or truncated)


def _signals(info: Mapping[str, Any]) -> dict[str, float]:
    """``info["signals"]``, checked (the scenario-env protocol's part (b))."""
    signals = info.get("signals")
    if not isinstance(signals, Mapping) or not signals:
        raise ConfigError(
            "a scenario env must report its signals as info['signals'] = {name: float} at "
            "reset and after every step (docs/frarl_library.md)"
        )
    return {str(k): float(v) for k, v in signals.items()}


# -- what the policy sees: the VecEnv wrappers' observation transforms ---------------------
class Stage:
    """One wrapper's observation transform in the closed loop (stateless by default).

    Args:
        name: The wrapper's class name (for messages).
        transform: Batched raw observations -> what the wrapper hands on.
    """

    stateful = False

    def __init__(self, name: str, transform: Callable[[Obs], Obs]) -> None:
        self.name, self.transform = name, transform

    def start(self, obs: Obs) -> Obs:
        """Transform the first observations of B new episodes."""
        return self.transform(obs)

    def __call__(self, obs: Obs) -> Obs:
        """Transform the observations of a step."""
        return self.transform(obs)


class FrameStackStage(Stage):
    """``VecFrameStack``: SB3's own ``StackedObservations``, one stack per simulated episode."""

    stateful = True

    def __init__(self, wrapper: VecFrameStack) -> None:
        super().__init__(type(wrapper).__name__, lambda obs: obs)
        self.template = wrapper.stacked_obs
        self.stacked: Any = None

    def start(self, obs: Obs) -> Obs:
        """Zero B stacks and push the first observations (SB3's reset)."""
        b = len(next(iter(obs.values()))) if isinstance(obs, Mapping) else len(obs)
        self.stacked = copy.deepcopy(self.template)
        subs = getattr(self.stacked, "sub_stacked_observations", None)
        for sub in [self.stacked] if subs is None else subs.values():
            sub.stacked_obs = np.zeros((b, *sub.stacked_shape), dtype=sub.stacked_obs.dtype)
        return self.stacked.reset(obs)

    def __call__(self, obs: Obs) -> Obs:
        """Push one step's observations (no episode ends inside a simulated episode)."""
        b = len(next(iter(obs.values()))) if isinstance(obs, Mapping) else len(obs)
        stacked, _ = self.stacked.update(obs, np.zeros(b, dtype=bool), [{} for _ in range(b)])
        return stacked


def _normalize_stage(wrapper: VecNormalize) -> Stage:
    """``VecNormalize.normalize_obs`` with the statistics frozen now (it never updates them)."""
    frozen = copy.copy(wrapper)  # shallow: only obs_rms is replaced, by a copy of today's
    frozen.obs_rms = copy.deepcopy(wrapper.obs_rms)
    return Stage(type(wrapper).__name__, frozen.normalize_obs)


def _passes_observations(wrapper: VecEnvWrapper) -> bool:
    """Whether ``wrapper`` is one of the wrappers known to hand observations on unchanged."""
    passing: tuple[type, ...] = (VecMonitor, VecCheckNan, VecVideoRecorder)
    rarl = sys.modules.get("frarl.rarl")  # imported wherever one was built
    if rarl is not None:
        passing += (rarl.InputControlledVecEnv,)
    return isinstance(wrapper, passing)


def observation_stages(env: VecEnv) -> list[Stage]:
    """The observation transforms of ``env``'s SB3 wrappers, from the base env up.

    Raises:
        ConfigError: Naming a wrapper whose effect on observations is unknown.
    """
    stages: list[Stage] = []
    while isinstance(env, VecEnvWrapper):
        name = type(env).__name__
        hook = getattr(type(env), "closed_loop_observation", None)
        if hook is not None:
            stages.append(Stage(name, env.closed_loop_observation))
        elif isinstance(env, VecNormalize):
            if env.norm_obs:
                stages.append(_normalize_stage(env))
        elif isinstance(env, VecFrameStack):
            stages.append(FrameStackStage(env))
        elif isinstance(env, VecTransposeImage):
            stages.append(Stage(name, env.transpose_observations))
        elif isinstance(env, VecExtractDictObs):
            stages.append(Stage(name, operator.itemgetter(env.key)))
        elif not _passes_observations(env):
            raise ConfigError(
                f"the training env is wrapped in {name}, a VecEnvWrapper that may change the "
                "observations the policy sees, and the falsifier's closed loop cannot apply "
                f"it: give {name} a method closed_loop_observation(obs) returning what it "
                "hands the policy for a batch of raw observations (obs itself if it does not "
                "change them), or apply it as a gymnasium wrapper inside each env"
            )
        env = env.venv
    return stages[::-1]


# -- how the policy acts -------------------------------------------------------------------
def is_recurrent(model: Any) -> bool:
    """Whether ``model``'s policy is recurrent (sb3-contrib's ``RecurrentActorCriticPolicy``)."""
    module = sys.modules.get("sb3_contrib.common.recurrent.policies")
    policy = getattr(model, "policy", None)
    return module is not None and isinstance(policy, module.RecurrentActorCriticPolicy)


def model_policy(model: Any) -> Policy:
    """``model``'s deterministic action as a batched policy (stateless models only).

    The mean action of a Gaussian actor-critic on Box observations
    (:func:`frarl.policy.deterministic_policy`, differentiable); ``predict(obs,
    deterministic=True)`` otherwise (Dict or image observations through the policy's own
    preprocessing); a plain callable as it is.
    """
    from gymnasium import spaces

    from frarl.policy import deterministic_policy

    if not hasattr(model, "predict"):
        plain: Policy = model
        return plain
    if isinstance(getattr(model, "observation_space", None), spaces.Box):
        mean_action: Policy = deterministic_policy(model)
        return mean_action

    def act(obs: Obs) -> np.ndarray:
        actions: np.ndarray = model.predict(obs, deterministic=True)[0]
        return actions

    return act


class EpisodePolicy:
    """A policy that keeps state through a simulated episode: frame stacks, an LSTM.

    :class:`GymClosedLoop` calls :meth:`start` with the number of episodes B, then the policy
    on all B observations once per step. The stages transform the raw observations as the
    training env's wrappers do; a recurrent model's LSTM state starts from
    ``episode_start = True`` and is carried from step to step.

    Args:
        model: An SB3 model (``predict``), or a batched callable for a stateless one.
        stages: The observation transforms (:func:`observation_stages`).
    """

    def __init__(self, model: Any, stages: list[Stage]) -> None:
        self.model, self.stages = model, stages
        self.recurrent = is_recurrent(model)
        self.act = None if self.recurrent else model_policy(model)
        self._state: Any = None
        self._first = True
        self._b = 0

    def start(self, b: int) -> None:
        """Begin B episodes: the next call is their first step."""
        self._first, self._b, self._state = True, b, None

    def __call__(self, obs: Obs) -> np.ndarray:
        """Actions of the B episodes for their observations this step."""
        first, self._first = self._first, False
        for stage in self.stages:
            obs = stage.start(obs) if first else stage(obs)
        if not self.recurrent:
            assert self.act is not None
            return self.act(obs)
        starts = np.full(self._b, first, dtype=bool)
        prediction: tuple[np.ndarray, Any] = self.model.predict(
            obs, state=self._state, episode_start=starts, deterministic=True
        )
        actions, self._state = prediction
        return actions


def model_closed_loop(
    model: Any, training_env: VecEnv, make_env: Callable[[], gym.Env] | None = None
) -> Any:
    """The System FRARL falsifies: ``model`` acting as it acts in ``training_env``.

    The policy sees the observations ``training_env``'s wrappers hand it
    (:func:`observation_stages`) and acts through :func:`model_policy`, or as an
    :class:`EpisodePolicy` when a stage or the policy keeps state (which needs the per-episode
    loop of :class:`GymClosedLoop`). Without observation wrappers and with a stateless policy
    this is :func:`closed_loop_of` of :func:`model_policy` (differentiable for the gradient
    falsifier where the env's batched loop is).

    Raises:
        ConfigError: On a wrapper of unknown effect, or a stateful policy (frame stack,
            recurrent) on an env whose batched ``closed_loop_system`` cannot carry its state.
    """
    stages = observation_stages(training_env)
    if not stages and not is_recurrent(model):
        return closed_loop_of(training_env, model_policy(model), make_env)
    if any(stage.stateful for stage in stages) or is_recurrent(model):
        policy: Any = EpisodePolicy(model, stages)
        system = closed_loop_of(training_env, policy, make_env)
        if not isinstance(system, GymClosedLoop):
            what = "a recurrent policy" if is_recurrent(model) else "VecFrameStack"
            raise ConfigError(
                f"{what} keeps state through an episode, which the env's batched "
                "closed_loop_system cannot carry: pass env_fn= (one scenario env) so the "
                "falsifier steps copies of it episode by episode"
            )
        return system
    act = model_policy(model)

    def seen(obs: Obs) -> np.ndarray:
        for stage in stages:
            obs = stage(obs)
        return act(obs)

    return closed_loop_of(training_env, seen, make_env)


def unwrap_vec_env(env: VecEnv) -> VecEnv:
    """The VecEnv under ``env``'s SB3 VecEnv wrappers (``env`` itself if it has none)."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


def closed_loop_of(
    training_env: VecEnv, policy: Policy, make_env: Callable[[], gym.Env] | None = None
) -> Any:
    """The System of ``policy`` (acting on raw observations) in ``training_env``'s world.

    Uses, in order: the VecEnv's own ``closed_loop_system(policy)`` (batched); its first
    env's (a gymnasium env offering one); :class:`GymClosedLoop` over ``make_env``, or over
    ``gymnasium.make`` of the training env's registered spec. :func:`model_closed_loop`
    puts a model's observation wrappers in front of the policy.

    Raises:
        ConfigError: If none applies (pass ``env_fn`` to :class:`frarl.FrarlCallback`).
    """
    base = unwrap_vec_env(training_env)
    if hasattr(base, "closed_loop_system"):
        return base.closed_loop_system(policy)
    envs = getattr(base, "envs", None)
    if envs:
        inner = envs[0].unwrapped
        if hasattr(inner, "closed_loop_system"):
            return inner.closed_loop_system(policy)
    if make_env is None:
        spec = training_env.get_attr("spec", indices=[0])[0]
        if spec is None:
            raise ConfigError(
                "cannot build the closed loop to falsify: the training env is not registered "
                "with gymnasium; pass env_fn= (a function returning one scenario env)"
            )
        kwargs = {k: v for k, v in (spec.kwargs or {}).items() if k != "render_mode"}
        make_env = lambda: gym.make(spec.id, **kwargs)  # noqa: E731 -- the registered env
    return GymClosedLoop(make_env, policy)


def as_vec_env(
    env: Any, env_fn: Callable[[], gym.Env] | None = None
) -> tuple[VecEnv, Callable[[], gym.Env] | None]:
    """``env`` as the VecEnv a closed loop is built from, and how to make copies of it.

    A VecEnv (the training envs, with their wrappers) comes back as it is; a gymnasium env
    is put in a one-env ``DummyVecEnv`` (not reset), its copies made by ``env_fn``, by
    ``gymnasium.make`` of its registered spec, or else as deep copies of it; an env id is
    made once with ``gymnasium.make``.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv

    if isinstance(env, VecEnv):
        return env, env_fn
    if isinstance(env, str):
        env_id = env
        env = gym.make(env_id)
        env_fn = env_fn or (lambda: gym.make(env_id))
    if not isinstance(env, gym.Env):
        raise ConfigError(
            f"expected a gymnasium env, an SB3 VecEnv or an env id, got {type(env).__name__}"
        )
    if env_fn is None and env.spec is None:
        template = env
        env_fn = lambda: copy.deepcopy(template)  # noqa: E731 -- an unregistered env
    return DummyVecEnv([lambda: env]), env_fn
