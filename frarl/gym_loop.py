"""The closed loop "policy + scenario env" as an ``mtlfalsify`` System, for any gymnasium env.

FRARL falsifies the *current deterministic policy* in closed loop (the paper's black box
Sigma). :func:`closed_loop_of` picks how: an env that offers a batched simulation
(``closed_loop_system(policy)`` on the VecEnv or on its first env, as the car-following envs
do) is used as it is; any other scenario env is driven by :class:`GymClosedLoop`, B copies
stepped in lockstep with one batched policy call per step.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from frarl.scenario_env import scenario_row
from mtlfalsify.errors import ConfigError
from mtlfalsify.trace import Trace

FloatArray = NDArray[np.float64]
Policy = Callable[[np.ndarray], np.ndarray]


class GymClosedLoop:
    """A scenario env and a policy as a batched System (signals from ``info["signals"]``).

    Candidate b resets copy b with ``options={"scenario": candidate b}`` (and ``seed``, so a
    stochastic env replays the same episode for the same candidate); sample k of the trace is
    the info after step k. After an episode ends every signal holds its last value.
    ``returns`` holds each candidate's sum of rewards over the last :meth:`simulate`.

    Args:
        make_env: Builds one scenario env (called once per copy, copies are reused).
        policy: Batched ``obs (B, ...) -> actions (B, ...)``.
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
        alive = np.ones(b, dtype=bool)
        self.returns = np.zeros(b)
        for _ in range(len(times) - 1):
            live = np.flatnonzero(alive)
            if live.size == 0:
                break
            actions = np.asarray(self.policy(np.stack([obs[i] for i in live])))
            for j, i in enumerate(live):
                o, reward, terminated, truncated, info = self._envs[i].step(actions[j])
                obs[i] = o
                self.returns[i] += float(reward)
                rows[i].append(_signals(info))
                alive[i] = not (terminated or truncated)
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


def _signals(info: Mapping[str, Any]) -> dict[str, float]:
    """``info["signals"]``, checked (the scenario-env protocol's part (b))."""
    signals = info.get("signals")
    if not isinstance(signals, Mapping) or not signals:
        raise ConfigError(
            "a scenario env must report its signals as info['signals'] = {name: float} at "
            "reset and after every step (docs/frarl_library.md)"
        )
    return {str(k): float(v) for k, v in signals.items()}


def unwrap_vec_env(env: VecEnv) -> VecEnv:
    """The VecEnv under ``env``'s SB3 VecEnv wrappers (``env`` itself if it has none)."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


def closed_loop_of(
    training_env: VecEnv, policy: Policy, make_env: Callable[[], gym.Env] | None = None
) -> Any:
    """The System FRARL falsifies: ``policy`` in closed loop with ``training_env``'s world.

    Uses, in order: the VecEnv's own ``closed_loop_system(policy)`` (batched); its first
    env's (a gymnasium env offering one); :class:`GymClosedLoop` over ``make_env``, or over
    ``gymnasium.make`` of the training env's registered spec.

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
