"""The state of the episodes in flight: what a checkpoint adds so a resume is exact.

A checkpoint is taken at an iteration boundary, when the policy has just been updated and
the next rollout has not started. The weights, Adam state and RNGs alone would restart every
env's episode on resume; these arrays let it continue each one exactly instead:

- the native VecEnv's simulator arrays and pending actions
  (:meth:`~frarl.car_following.envs.vec_env.CarFollowingVecEnv.episode_state`), or on a user's env
  each copy's state and wrapper counters (:class:`frarl.training.gym_episodes.VecGymEpisodes`);
- SB3's ``VecMonitor``: running return and length of each env's episode, episodes counted;
- the agent: ``_last_obs`` and ``_last_episode_starts`` (SB3 would otherwise reset the env
  at ``learn``), and the ``ep_info_buffer`` / ``ep_success_buffer`` the ``rollout/*`` log
  keys average over (kept with their dtypes, so logged means are bit-identical too).

Arrays are keyed ``<role>/<name>`` (``protagonist``, ``adversary``) and saved as ``.npz``.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from frarl.rarl import InputControlledVecEnv
from frarl.training.gym_episodes import VecGymEpisodes


def _simulator(env: VecEnv) -> Any:
    """What holds the episodes' state: a batched VecEnv with the hooks, or the env's copies.

    The VecEnv under the SB3 wrappers if its class offers ``episode_state`` and
    ``restore_episode_state`` (a batched simulator such as the car-following one), else the
    gymnasium copies under it if every one does (:class:`VecGymEpisodes`), else None.
    """
    inner = env
    while isinstance(inner, VecEnvWrapper):
        inner = inner.venv
    if all(hasattr(type(inner), hook) for hook in ("episode_state", "restore_episode_state")):
        return inner
    return VecGymEpisodes.of(env)


def _monitor(env: VecEnv) -> VecMonitor | None:
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecMonitor):
            return env
        env = env.venv
    return None


def capture(model: Any, env: VecEnv, role: str) -> dict[str, np.ndarray]:
    """The episode state of ``model`` training on ``env``, keyed ``<role>/<name>``.

    Nothing (an empty dict) for a user's env whose copies lack the resume hooks
    (:mod:`frarl.training.gym_episodes`): a resume restarts their episodes.
    """
    simulator = _simulator(env)
    if simulator is None:
        return {}
    arrays = {f"env.{k}": v for k, v in simulator.episode_state().items()}
    monitor = _monitor(env)
    if monitor is not None:
        arrays["monitor.returns"] = np.array(monitor.episode_returns)
        arrays["monitor.lengths"] = np.array(monitor.episode_lengths)
        arrays["monitor.count"] = np.array(monitor.episode_count, dtype=np.int64)
    if model._last_obs is not None:
        arrays["last_obs"] = np.array(model._last_obs)
        arrays["last_episode_starts"] = np.array(model._last_episode_starts)
    infos = list(model.ep_info_buffer or [])
    if infos:
        for key in ("r", "l", "t"):
            arrays[f"ep_info.{key}"] = np.array([info[key] for info in infos])
    arrays["ep_success"] = np.array(list(model.ep_success_buffer or []), dtype=bool)
    return {f"{role}/{k}": v for k, v in arrays.items()}


def restore(model: Any, env: VecEnv, role: str, saved: dict[str, np.ndarray]) -> None:
    """Put back what :func:`capture` returned for ``role`` (nothing if it is absent).

    Raises:
        ValueError: If the arrays do not fit ``env`` (another ``n_envs``, another simulator).
    """
    prefix = f"{role}/"
    arrays = {k.removeprefix(prefix): v for k, v in saved.items() if k.startswith(prefix)}
    if not arrays:
        return
    simulator = _simulator(env)
    assert simulator is not None  # capture saved nothing for envs without the hooks
    simulator.restore_episode_state(
        {k.removeprefix("env."): v for k, v in arrays.items() if k.startswith("env.")}
    )
    monitor = _monitor(env)
    if monitor is not None and "monitor.returns" in arrays:
        monitor.episode_returns = np.array(arrays["monitor.returns"])
        monitor.episode_lengths = np.array(arrays["monitor.lengths"])
        monitor.episode_count = int(arrays["monitor.count"])
    if "last_obs" in arrays:
        model._last_obs = np.array(arrays["last_obs"])
        model._last_episode_starts = np.array(arrays["last_episode_starts"])
        _rearm_wrappers(env, model._last_obs)
    window = model._stats_window_size
    infos = []
    if "ep_info.r" in arrays:
        r, length, t = arrays["ep_info.r"], arrays["ep_info.l"], arrays["ep_info.t"]
        infos = [{"r": r[i], "l": length[i], "t": float(t[i])} for i in range(r.size)]
    model.ep_info_buffer = deque(infos, maxlen=window)
    model.ep_success_buffer = deque(arrays["ep_success"].tolist(), maxlen=window)


def _rearm_wrappers(env: VecEnv, last_obs: np.ndarray) -> None:
    """Give wrappers that remember the last observation (RARL's input control) the saved one."""
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, InputControlledVecEnv):
            env.remember_observation(last_obs)
        env = env.venv
