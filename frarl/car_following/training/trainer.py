"""Car-following runs (``system: ba|acc``): the core trainer on the native batched VecEnv.

:class:`CarFollowingTrainer` is a :class:`frarl.training.trainer.Trainer` that replaces only the
world: the training env (:class:`~frarl.car_following.envs.vec_env.CarFollowingVecEnv` over the
dataset's ``train`` split, in RARL's input control of the leader for ``rarl``), the FRARL
callback (the system's spec and the config's named search spaces,
:func:`~frarl.car_following.training.falsification.frarl_callback`: the same public
:class:`frarl.FrarlCallback` a user passes to ``PPO.learn``), the RARL adversary (the leader's
acceleration), the learning curves (the paper's metrics on fixed subsets of the ``test`` and
``random`` sets), and the Generators and pool a checkpoint carries. The loop, the hooks, the
checkpoints, the resume, the logs and the run lock are the core's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from frarl.callback import FrarlCallback
from frarl.car_following.evaluation import evaluate
from frarl.car_following.training.data import fixed_subset, scenario_set
from frarl.car_following.training.envs import (
    env_generator,
    keep_generator,
    make_vec_env,
    world_params,
)
from frarl.car_following.training.falsification import (
    frarl_callback,
    load_checkpoint_pool,
    pool_scenarios,
)
from frarl.car_following.training.rarl import CarFollowingAdversary, make_role_env
from frarl.counterexamples import CounterexamplePool
from frarl.training.logs import append_row
from frarl.training.trainer import Trainer
from mtlfalsify.atomic import write_with


class CarFollowingTrainer(Trainer):
    """A car-following run: :class:`~frarl.training.trainer.Trainer` with the native VecEnv."""

    def build_world(self) -> None:
        """The training env (``self.env``) and the learning-curve scenario sets."""
        cfg = self.cfg
        self.train_set = scenario_set(cfg.env, "train")
        ev = cfg.evaluation
        self.curve_sets = {
            name: fixed_subset(scenario_set(cfg.env, name), ev.n_scenarios, ev.seed)
            for name in ("test", "random")
        }
        if cfg.method == "rarl":
            self.env = make_role_env(cfg, self.train_set, seed=cfg.seed, role="protagonist")
        else:
            self.env = make_vec_env(cfg, self.train_set, seed=cfg.seed)

    def make_frarl(self) -> FrarlCallback:
        """The run's FRARL callback (the public one, :mod:`frarl.callback`)."""
        return frarl_callback(self.cfg, self.run)

    def make_adversary(self) -> CarFollowingAdversary:
        """The run's RARL adversary: the leader's acceleration (agent and env)."""
        return CarFollowingAdversary(self.cfg, self.model, self.train_set)

    def env_generators(self) -> dict[str, np.random.Generator]:
        """The training env's numpy Generator (saved in checkpoints)."""
        return {"env": env_generator(self.env)}

    def keep_env_generators(self) -> None:
        """Keep the restored Generator states through the reseed ``PPO.load`` schedules."""
        keep_generator(self.env)

    def load_pool(self, path: Path) -> CounterexamplePool:
        """A checkpoint's pool, also in the ScenarioSet format of older versions."""
        return load_checkpoint_pool(path, self.cfg.falsification.pool_size)

    def evaluate_curves(self) -> None:
        """Evaluate the deterministic policy on the fixed subsets; append to curves.csv."""
        step = self.model.num_timesteps
        for name, scenarios in self.curve_sets.items():
            m = evaluate(
                self.model,
                scenarios,
                system=self.cfg.system,
                name=name,
                specs=False,
                params=world_params(self.cfg.env),
            )
            append_row(
                self.run.curves_csv,
                {
                    "step": step,
                    "scenarios": name,
                    "mean_reward": m.mean_reward,
                    "mean_safe_distance_violations": m.mean_safe_distance_violations,
                    "collision_rate": m.collision_rate,
                    "reverse_rate": m.reverse_rate,
                },
            )
            self.model.logger.record(f"eval_{name}/mean_reward", m.mean_reward)
            self.model.logger.record(f"eval_{name}/collision_rate", m.collision_rate)
            self.model.logger.record(
                f"eval_{name}/safe_distance_violations", m.mean_safe_distance_violations
            )

    def save_final_pool(self) -> None:
        """Write the FRARL pool as ``falsified_pool.npz`` (the scenarios the env plays)."""
        assert self.frarl is not None
        scenarios = pool_scenarios(self.frarl.pool.arrays)
        assert scenarios is not None
        write_with(self.run.pool, scenarios.save, overwrite=True)
