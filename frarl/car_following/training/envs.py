"""The training side's view of the car-following world: envs, policies, closed loop, spec.

Everything training needs from :mod:`frarl.car_following.envs` and :mod:`mtlfalsify` goes through
here, so the trainer, the adversaries and the evaluation agree on one construction of each:

- :func:`make_vec_env`: the native batched VecEnv, wrapped in SB3's ``VecMonitor`` (episode
  statistics for the ``rollout/*`` log keys);
- :func:`closed_loop_system` and :func:`search_space`: the falsification problem of eq. (7);
- :func:`spec_for`: the safety spec of the run's system (``specs/frarl/<system>.mtl``).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor

from frarl.car_following.envs.closed_loop import ClosedLoopSystem
from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, CarFollowingParams
from frarl.car_following.envs.vec_env import CarFollowingVecEnv
from frarl.car_following.scenarios.adversarial import scenarios_from_values
from frarl.car_following.scenarios.base import ScenarioSet, ScenarioSource
from frarl.car_following.training.config import (
    SEARCH_SPACES,
    CarFollowingConfig,
    CarFollowingEnvConfig,
    CarFollowingFalsificationConfig,
)
from frarl.policy import deterministic_policy
from mtlfalsify.errors import ConfigError, did_you_mean
from mtlfalsify.falsify.space import InputSignal, SearchSpace
from mtlfalsify.resources import shipped_spec
from mtlfalsify.spec import Spec, load


def world_params(env: CarFollowingEnvConfig) -> CarFollowingParams:
    """The car-following world of a run: the paper's constants with the config's standstill."""
    if env.standstill == DEFAULT_PARAMS.standstill:
        return DEFAULT_PARAMS
    return CarFollowingParams(standstill=env.standstill)


def make_vec_env(cfg: CarFollowingConfig, scenarios: ScenarioSource, *, seed: int) -> VecEnv:
    """The run's training VecEnv: ``env.n_envs`` pairs drawing from ``scenarios``."""
    env = CarFollowingVecEnv(
        cfg.env.n_envs,
        cfg.system,
        scenarios,
        seed=seed,
        params=world_params(cfg.env),
        safe_distance_weight=cfg.env.safe_distance_weight,
        action_rate_weight=cfg.env.action_rate_weight,
        keep_up_bonus=cfg.env.keep_up_bonus,
    )
    return VecMonitor(env)


def base_env(env: VecEnv) -> CarFollowingVecEnv:
    """The native car-following VecEnv under any SB3 wrappers."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if not isinstance(env, CarFollowingVecEnv):
        raise TypeError(f"expected a CarFollowingVecEnv underneath, got {type(env).__name__}")
    return env


def set_scenario_source(env: VecEnv, source: ScenarioSource) -> None:
    """Make every episode that starts from now on draw its scenario from ``source``."""
    base_env(env).set_scenario_source(source)


def env_generator(env: VecEnv) -> np.random.Generator:
    """The Generator the env draws scenarios and initial gaps from (saved in checkpoints)."""
    return base_env(env)._rng  # CarFollowingVecEnv has no public accessor for it yet


def keep_generator(env: VecEnv) -> None:
    """Cancel the reseed SB3 schedules on ``PPO.load`` so a restored Generator state survives.

    ``PPO.load`` calls ``env.seed(seed)``; SB3 VecEnvs apply a pending seed at the next
    ``reset()``, which would restart the scenario stream of a resumed run from its beginning.
    """
    base_env(env)._reset_seeds()


def spec_for(cfg: CarFollowingConfig) -> Spec:
    """The falsification spec of a run: ``falsification.spec``/``spec_name``, or the shipped one."""
    f = cfg.falsification
    return _load_spec(str(f.spec or shipped_spec(f"frarl/{cfg.system}.mtl")), f.spec_name)


@functools.lru_cache(maxsize=16)
def _load_spec(path: str, name: str) -> Spec:
    """Parse a spec once per process: every falsification round reuses its compiled monitor."""
    return load(path, name=name)


#: Named search spaces (``falsification.spaces``, ``frarl falsify --space``): ``train`` is the
#: config's own (eq. 7); ``rich`` is issue 12's richer one that training never used by default:
#: the leader's acceleration piecewise constant on 40 segments of 0.5 s (every signal of at
#: most 40 segments whose switches lie on the 0.5 s grid), the full [0, 40] m gap offset and
#: [0, 40] m/s leader speed, with the config's ``accel_bounds``.
SPACES = SEARCH_SPACES
RICH_SEGMENTS = 40
RICH_GAP_BOUNDS = (0.0, 40.0)
RICH_VELOCITY_BOUNDS = (0.0, 40.0)


def search_space(f: CarFollowingFalsificationConfig, name: str = "train") -> SearchSpace:
    """The falsifier's search space of eq. (7) for the closed loop.

    ``train``: x0 = ``gap_offset`` in ``gap_bounds`` metres above the start floor
    max(s_safe, 1 m) (the paper's [s_safe, s_safe + 40]) and ``v_lead0`` in
    ``velocity_bounds``; u = ``a_lead`` in ``accel_bounds`` with ``control_points`` knots over
    the 20 s episode, sampled at 25 Hz. ``rich``: see :data:`SPACES`. Both decode to the same
    names, so their counterexamples share one pool.

    Raises:
        ConfigError: If ``name`` is not in :data:`SPACES`.
    """
    params = DEFAULT_PARAMS
    horizon = params.max_steps * params.dt
    if name == "train":
        initial = {"gap_offset": f.gap_bounds, "v_lead0": f.velocity_bounds}
        signal = InputSignal(f.accel_bounds, f.control_points, f.interpolation)
    elif name == "rich":
        initial = {"gap_offset": RICH_GAP_BOUNDS, "v_lead0": RICH_VELOCITY_BOUNDS}
        signal = InputSignal(f.accel_bounds, RICH_SEGMENTS, "constant")
    else:
        raise ConfigError(f"unknown search space '{name}'{did_you_mean(name, SPACES)}")
    return SearchSpace(initial=initial, inputs={"a_lead": signal}, horizon=horizon, dt=params.dt)


def closed_loop_system(
    model: Any, system: str, params: CarFollowingParams = DEFAULT_PARAMS
) -> ClosedLoopSystem:
    """The black box Sigma of the paper: the deterministic policy in the car-following loop.

    For an SB3 actor-critic the system is also differentiable (``simulate_torch``, see
    :mod:`frarl.car_following.envs.differentiable`), so ``falsification.method: gradient`` can
    attack it; its numpy ``simulate`` is the same either way. ``params``: the world (e.g. the run's
    :func:`world_params`).
    """
    from frarl.car_following.envs.differentiable import closed_loop

    return closed_loop(system, deterministic_policy(model), params)


def candidates_to_scenarios(
    x0: dict[str, np.ndarray], inputs: dict[str, np.ndarray]
) -> ScenarioSet:
    """Turn falsifier candidates (closed-loop x0 and inputs, batched) into env scenarios.

    :func:`~frarl.car_following.scenarios.adversarial.scenarios_from_values` on their union: the
    leader is placed exactly as :class:`ClosedLoopSystem` places it, and the first ``max_steps``
    input samples are the per-step accelerations, so the env replays the falsifier's simulation.
    """
    return scenarios_from_values({**x0, **inputs})
