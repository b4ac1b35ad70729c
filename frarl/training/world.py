"""What a run trains and is tested on: a scenario env by id (the core's), or a client's system.

A run config names either a gymnasium scenario env (``env: {id: ..., kwargs: ...}``) or a
built-in system (``system: ba|acc``, :data:`frarl.registration.SYSTEM_WORLDS`).
:func:`world_of` picks its :class:`World`. Everything that differs between the two (the
trainer, the policy's spaces, the closed loop, spec and search space a run is falsified on,
its evaluation sets and metrics) is a method of the World, so the trainer, ``frarl evaluate``
and ``frarl falsify`` (:mod:`frarl.training.post`, :mod:`frarl.training.falsify_jobs`), the
sweep and the CLI have one code path for both.

:class:`World` is a scenario env's, built from the public API only: SB3's ``make_vec_env``
over the gymnasium id with :class:`frarl.ScenarioWrapper`, :class:`frarl.FrarlCallback` with
the config's spec file and ``falsification.space`` (:meth:`mtlfalsify.SearchSpace.from_dict`),
:mod:`frarl.rarl` with the space's inputs as the adversary's actions, and
:class:`frarl.gym_loop.GymClosedLoop` (or the env's own batched closed loop) for evaluation
and falsification. The car-following client specialises it
(:class:`frarl.car_following.training.world.CarFollowingWorld`); the core imports no client.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from frarl import rarl
from frarl.gym_loop import unwrap_vec_env
from frarl.registration import system_world
from frarl.scenario_env import ScenarioWrapper
from frarl.training import gym_episodes
from frarl.training.config import TrainConfig
from frarl.training.env_kwargs import kwargs_problem
from frarl.training.ppo import load_ppo, make_ppo
from frarl.training.run_policy import (
    check_policy_file,
    evaluate_user_policy,
    make_user_env,
    user_space,
    user_spec,
)
from frarl.world_options import WorldOption, refuse_options
from mtlfalsify.errors import ConfigError
from mtlfalsify.spec import Spec

KEY = "falsification.space"

#: The learning-curve columns of a scenario-env run (keys of ``evaluate_user_policy``'s metrics).
CURVE_COLUMNS = ("mean_return", "violation_rate", "mean_robustness", "min_robustness")


def user_vec_env(cfg: TrainConfig, seed: int) -> VecEnv:
    """``cfg.env.n_envs`` copies of the config's env, each in a :class:`ScenarioWrapper`.

    Raises:
        ConfigError: If gymnasium cannot make ``env.id``, or ``env.kwargs`` names a keyword
            its entry point does not take (a ``module:Env-v0`` id is checked here, once its
            module is imported; a registered id already when the config loads).
    """
    problem = kwargs_problem(cfg.env.id, cfg.env.kwargs, import_modules=True)
    if problem is not None:
        raise ConfigError(f"env.kwargs.{problem[0]}: {problem[1]}")
    try:
        return make_vec_env(
            cfg.env.id,
            n_envs=cfg.env.n_envs,
            seed=seed,
            env_kwargs=dict(cfg.env.kwargs),
            wrapper_class=ScenarioWrapper,
        )
    except ConfigError:
        raise
    except Exception as exc:  # gymnasium's NameNotFound, ModuleNotFoundError, bad kwargs, ...
        raise ConfigError(f"env.id: cannot make '{cfg.env.id}': {exc}") from None


def spec_name(falsification: Any) -> str | None:
    """The spec to take from the file: the config's name, or None for the file's own."""
    return falsification.spec_name if falsification.spec_name != "safety" else None


class RarlAdversary:
    """A run's RARL adversary: a PPO agent whose actions are the inputs of its env.

    Args:
        cfg: The run config (``rarl`` section, ``warmup_steps``, ``ppo``).
        protagonist: The protagonist PPO agent (on an ``InputControlledVecEnv``, protagonist).
        env: The adversary's own env (an ``InputControlledVecEnv`` in role ``adversary``).
    """

    def __init__(self, cfg: TrainConfig, protagonist: Any, env: VecEnv) -> None:
        self.cfg, self.protagonist, self.env = cfg, protagonist, env
        self.model = make_ppo(cfg.ppo, env, seed=cfg.seed + 1)

    def generators(self) -> dict[str, np.random.Generator]:
        """The Generators of the adversary's env (their states go into checkpoints)."""
        return {f"adversary_{k}": g for k, g in gym_episodes.generators(self.env).items()}

    def keep_generators(self) -> None:
        """Keep the restored Generator states through the reseed ``PPO.load`` schedules."""
        unwrap_vec_env(self.env)._reset_seeds()

    def load(self, folder: Path) -> None:
        """Restore the adversary agent (weights, Adam state, step count) from a checkpoint."""
        path = folder / "adversary.zip"
        if path.is_file():
            self.model = load_ppo(path, self.cfg.ppo, self.env, device=self.cfg.ppo.device)
            self.keep_generators()

    def fit(self, callback: BaseCallback | None) -> None:
        """Train to ``total_steps`` with :func:`frarl.rarl.learn`; ``callback`` is mu's."""
        cfg = self.cfg
        rarl.learn(
            self.protagonist,
            self.model,
            cfg.total_steps,
            warmup_steps=cfg.warmup_steps,
            protagonist_iterations=cfg.rarl.protagonist_iterations,
            adversary_iterations=cfg.rarl.adversary_iterations,
            callback=callback,
            spec=cfg.falsification.spec,
            spec_name=spec_name(cfg.falsification),
        )


class World:
    """A run on a gymnasium scenario env (``env.id``): what it trains and is tested on.

    ``cli_options`` are the options the World adds to ``frarl evaluate`` / ``frarl falsify``
    (:mod:`frarl.world_options`; a scenario env's: none). Every method that tests a policy
    takes them as ``options`` (``{dest: value}``, those given).
    """

    cli_options: tuple[WorldOption, ...] = ()

    def trainer(self) -> type:
        """The run's trainer class (:class:`frarl.training.trainer.Trainer`)."""
        from frarl.training.trainer import Trainer

        return Trainer

    def evaluation_sets(self, cfg: TrainConfig) -> tuple[str, ...]:
        """The sets ``frarl evaluate`` (and ``frarl train`` at the end) measures a run on.

        ``test`` (seeded draws from ``falsification.space``, :meth:`evaluate`) where the
        config has a spec and a search space, else none.
        """
        f = cfg.falsification
        return ("test",) if f.spec is not None and f.space else ()

    def load_policy(self, path: str | Path, cfg: TrainConfig) -> Any:
        """The PPO agent saved at ``path`` by a run of ``cfg``, loaded without unpickling.

        Its spaces come from one copy of the env (``env.id`` with ``env.kwargs``); the zip's
        plain entries are checked first (:func:`~frarl.training.run_policy.check_policy_file`).

        Raises:
            ConfigError: If the file cannot be loaded or the env cannot be made.
        """
        check_policy_file(path)
        return load_ppo(path, cfg.ppo, self._one_env(cfg), device=cfg.ppo.device)

    def _one_env(self, cfg: TrainConfig) -> VecEnv:
        one = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, n_envs=1))
        return user_vec_env(one, cfg.seed)

    def run_label(self, cfg: TrainConfig) -> str:
        """The run in a refusal of an option (``env.id frarl/Pendulum-v0``)."""
        return f"env.id {cfg.env.id}"

    def with_options(self, cfg: TrainConfig, options: Mapping[str, Any]) -> TrainConfig:
        """``cfg`` as ``options`` change it (a scenario env's: unchanged).

        Raises:
            ConfigError: On an option the World does not declare, naming whose it is.
        """
        refuse_options(self.cli_options, options, self.run_label(cfg))
        return cfg

    def policy(self, cfg: TrainConfig, model: Any, options: Mapping[str, Any] | None = None) -> Any:
        """The policy ``frarl evaluate`` and ``frarl falsify`` test: the run's own."""
        return model

    def falsification_folder(self, run: Any, options: Mapping[str, Any]) -> Path:
        """Where ``frarl falsify`` writes by default: the run's ``falsification/``."""
        folder: Path = run.falsification_dir
        return folder

    def falsification_problem(
        self, cfg: TrainConfig, model: Any, options: Mapping[str, Any] | None = None
    ) -> tuple[Any, Spec, Any]:
        """The closed loop (deterministic policy), spec and search space a run is falsified on.

        :func:`frarl.gym_loop.closed_loop_of` (the env's batched closed loop where it offers
        one, else :class:`frarl.gym_loop.GymClosedLoop`), the config's spec and
        ``falsification.space``.

        Raises:
            ConfigError: On no spec or space.
        """
        from frarl.gym_loop import closed_loop_of
        from frarl.policy import deterministic_policy

        spec, search = user_spec(cfg), user_space(cfg, "falsify")  # config errors before work
        system = closed_loop_of(self._one_env(cfg), deterministic_policy(model), make_user_env(cfg))
        return system, spec, search

    def evaluate(
        self,
        cfg: TrainConfig,
        model: Any,
        scenarios: str,
        *,
        n: int | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """The metrics of a run's policy on ``scenarios`` (``steps`` is added by the caller).

        One set, ``test``: ``n`` (default ``evaluation.n_scenarios``) seeded draws from the
        search space (:func:`frarl.training.run_policy.evaluate_user_policy`).

        Raises:
            ConfigError: On another set, or no spec or search space.
        """
        if scenarios != "test":
            raise ConfigError(
                f"--scenarios {scenarios}: a run on env.id {cfg.env.id} has one evaluation set "
                "(test: seeded draws from falsification.space)"
            )
        return evaluate_user_policy(cfg, model, n)

    def evaluation_name(
        self, cfg: TrainConfig, scenarios: str, options: Mapping[str, Any] | None = None
    ) -> str:
        """The name full-set metrics are saved under (``evaluation/<name>.json``): the set's."""
        return scenarios

    def summary_fields(
        self, cfg: TrainConfig, options: Mapping[str, Any] | None = None
    ) -> dict[str, Any]:
        """What the world adds to a ``frarl falsify`` summary: the space (``train``)."""
        return {"space": "train"}

    def metrics_line(self, scenarios: str, metrics: Mapping[str, Any]) -> str:
        """One human-readable line of :meth:`evaluate`'s metrics (``frarl train``/``evaluate``).

        A scenario env's: episodes, the violation rate of the spec, the robustness and the
        return (the keys of :func:`~frarl.training.run_policy.evaluate_user_policy`).
        """
        m = metrics
        return (
            f"{scenarios:>6}: {m['n_episodes']} episodes, {m['spec']} violated in "
            f"{100 * m['violation_rate']:.3f}%, robustness mean {m['mean_robustness']:.4g} "
            f"min {m['min_robustness']:.4g}, mean return {m['mean_return']:.4f}"
        )


def world_of(cfg: TrainConfig) -> World:
    """The World of a run config: its system's (``system``), else a scenario env's."""
    return World() if cfg.system is None else system_world(cfg.system)
