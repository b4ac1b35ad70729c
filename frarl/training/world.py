"""``frarl train`` on a user's scenario env (``env: {id: ..., kwargs: ...}`` in the config).

The run is built from the public API: SB3's ``make_vec_env`` over the gymnasium id with
:class:`frarl.ScenarioWrapper`, the paper's PPO (:func:`frarl.training.ppo.make_ppo`), and
:class:`frarl.FrarlCallback` (``frarl``) or :mod:`frarl.rarl` (``rarl``) with the config's spec
file and search space (:meth:`mtlfalsify.SearchSpace.from_dict`). It trains in the
car-following runs' loop (:class:`UserEnvTrainer` is a
:class:`~frarl.training.trainer.Trainer`), so it gets the same
run folder: learning curves (``curves.csv``), checkpoints every ``checkpoint.every_steps``,
``frarl train --resume`` (bit for bit where the env offers the resume hooks of
:mod:`frarl.training.gym_episodes`), the run lock, ``progress.csv``,
``falsification_log.csv``, ``model.zip`` (and ``adversary.zip``, ``falsified_pool.npz``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from frarl import rarl
from frarl.callback import FrarlCallback
from frarl.car_following.training.rarl import RarlAdversary
from frarl.env_checker import check_scenario_env
from frarl.gym_loop import unwrap_vec_env
from frarl.scenario_env import ScenarioWrapper
from frarl.training import gym_episodes
from frarl.training.config import TrainConfig
from frarl.training.env_kwargs import kwargs_problem
from frarl.training.falsification import callback_options
from frarl.training.logs import append_row
from frarl.training.ppo import load_ppo, make_ppo
from frarl.training.run_policy import evaluate_user_policy
from frarl.training.trainer import Trainer
from mtlfalsify.atomic import write_with
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import SearchSpace

KEY = "falsification.space"


def user_vec_env(cfg: TrainConfig, seed: int) -> VecEnv:
    """``cfg.env.n_envs`` copies of the user's env, each in a :class:`ScenarioWrapper`.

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


class UserEnvTrainer(Trainer):
    """A run of PPO, RARL or FRARL on a user's env: :class:`Trainer` with the user's world.

    The loop, the iteration-boundary hooks, the checkpoints, the resume, the logs and the run
    lock are the car-following run's; only the world differs: the training env
    (:func:`user_vec_env`), the FRARL callback (the config's spec file and
    ``falsification.space``), the RARL adversary (:class:`UserEnvAdversary`), the learning
    curves (:func:`frarl.training.run_policy.evaluate_user_policy` on the fixed ``test`` draw,
    every ``evaluation.every_steps``), and the episode state and Generators a checkpoint
    carries (:mod:`frarl.training.gym_episodes`).
    """

    def build_world(self) -> None:
        """The user's env (in RARL's input control for ``rarl``); no car-following data."""
        cfg = self.cfg
        f = cfg.falsification
        self.space = SearchSpace.from_dict(f.space, KEY) if f.space else None
        self.train_set = None
        self.curve_sets = {}
        self.env = user_vec_env(cfg, cfg.seed)
        if self.space is not None and cfg.method != "frarl":  # FrarlCallback checks its own
            check_scenario_env(self.env, self.space, f.spec, spec_name=_spec_name(f))
        if cfg.method == "rarl":
            assert self.space is not None  # USER_ENV_NEEDS in the config checks
            self.env = rarl.InputControlledVecEnv(self.env, self.space, "protagonist")
        f = cfg.falsification
        self.curves = bool(cfg.evaluation.every_steps) and None not in (f.spec, f.space)
        if cfg.evaluation.every_steps and not self.curves:
            print(
                f"frarl: no learning curves for env.id {cfg.env.id}: they need "
                "falsification.spec and falsification.space (or set evaluation.every_steps: 0)",
                file=sys.stderr,
            )

    def make_frarl(self) -> FrarlCallback:
        """The public callback with the config's spec file and search space."""
        f = self.cfg.falsification
        return FrarlCallback(
            f.spec,
            self.space,
            spec_name=_spec_name(f),
            **callback_options(self.cfg, self.run.falsification_log),
        )

    def make_adversary(self) -> UserEnvAdversary:
        """RARL's adversary on its own copies of the user's env."""
        return UserEnvAdversary(self.cfg, self.model, self.space)

    def env_generators(self) -> dict[str, np.random.Generator]:
        """The Generators of every copy of the env (:func:`gym_episodes.generators`)."""
        return gym_episodes.generators(self.env)

    def keep_env_generators(self) -> None:
        """Drop the reseed ``PPO.load`` schedules (it would apply at a reset of the VecEnv)."""
        unwrap_vec_env(self.env)._reset_seeds()
        if gym_episodes.VecGymEpisodes.of(self.env) is None:
            print(
                f"frarl: env.id {self.cfg.env.id} has no episode_state()/"
                "restore_episode_state(): the resumed run starts new episodes",
                file=sys.stderr,
            )

    def evaluate_curves(self) -> None:
        """The deterministic policy on the fixed ``test`` draw; a row of ``curves.csv``."""
        if not self.curves:
            return
        step = self.model.num_timesteps
        m = evaluate_user_policy(self.cfg, self.model)
        row = {"step": step, "scenarios": "test", **{k: m[k] for k in CURVE_COLUMNS}}
        append_row(self.run.curves_csv, row)
        for key in CURVE_COLUMNS:
            self.model.logger.record(f"eval_test/{key}", m[key])

    def save_final_pool(self) -> None:
        """Write the FRARL pool (what the search space decodes) as ``falsified_pool.npz``."""
        assert self.frarl is not None
        write_with(self.run.pool, self.frarl.pool.save, overwrite=True)


def _spec_name(falsification: Any) -> str | None:
    """The spec to take from the file: the config's name, or None for the file's own."""
    return falsification.spec_name if falsification.spec_name != "safety" else None


#: The learning-curve columns of a user-env run (keys of ``evaluate_user_policy``'s metrics).
CURVE_COLUMNS = ("mean_return", "violation_rate", "mean_robustness", "min_robustness")


class UserEnvAdversary(RarlAdversary):
    """The RARL adversary of a user-env run: the input signals of ``falsification.space``.

    Args:
        cfg: The run config.
        protagonist: The protagonist PPO agent (on ``InputControlledVecEnv``, protagonist).
        space: The search space whose inputs the adversary's actions are.
    """

    def __init__(self, cfg: TrainConfig, protagonist: Any, space: SearchSpace | None) -> None:
        assert space is not None
        self.cfg, self.protagonist = cfg, protagonist
        self.env = rarl.InputControlledVecEnv(user_vec_env(cfg, cfg.seed + 1), space, "adversary")
        self.model = make_ppo(cfg.ppo, self.env, seed=cfg.seed + 1)

    def generators(self) -> dict[str, np.random.Generator]:
        """The Generators of the adversary's copies of the env."""
        return {f"adversary_{k}": g for k, g in gym_episodes.generators(self.env).items()}

    def load(self, folder: Path) -> None:
        """Restore the adversary agent from a checkpoint."""
        path = folder / "adversary.zip"
        if path.is_file():
            self.model = load_ppo(path, self.cfg.ppo, self.env, device=self.cfg.ppo.device)
            unwrap_vec_env(self.env)._reset_seeds()
