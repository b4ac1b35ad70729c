"""RARL (Pinto et al. 2017, as the paper uses it) in ``frarl train``: the leader is the adversary.

Two PPO agents with the same hyper-parameters: the protagonist mu controls the ego's
acceleration and maximises r (eq. 13 / 14); the adversary nu controls the leader's
acceleration, bounded to ``rarl.accel_bounds``, and maximises ``r_adv = -r``. The schedule is
the public :func:`frarl.rarl.learn` (one RARL implementation for car following and for a user's
env): after the same warm-up as FRARL (to the first iteration boundary past ``warmup_steps``,
protagonist alone on dataset scenarios), rounds of N_nu adversary iterations (mu frozen)
followed by N_mu protagonist iterations (nu frozen). This module only builds the car-following
pieces (the core's :class:`frarl.training.world.RarlAdversary` does the rest): each role's env
(:func:`make_role_env`, the public :class:`frarl.rarl.InputControlledVecEnv` with the one input
``a_lead``) and the adversary agent, and restores the adversary from a checkpoint; the schedule
resumes from the two models' step counts.

Each role has its own VecEnv (SB3 keeps the last observation of the env it trains on in
``_last_obs``; sharing one env between two models would hand each a stale observation), and
the frozen opponent is queried once per batched step for all cars at once. Both agents observe
the paper's Table I features; both sample stochastic actions while training, as in RARL.
The leader's initial gap and velocity still come from the dataset scenario; during the warm-up
the leader follows the scenario's recorded accelerations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from frarl import rarl
from frarl.car_following.scenarios.base import ScenarioSet
from frarl.car_following.training.config import CarFollowingConfig
from frarl.car_following.training.envs import env_generator, keep_generator, make_vec_env
from frarl.training.world import RarlAdversary

if TYPE_CHECKING:
    from stable_baselines3 import PPO


class CarFollowingAdversary(RarlAdversary):
    """The RARL adversary of a car-following run: the leader's acceleration, on its own env.

    Args:
        cfg: The run config (``rarl`` section, ``warmup_steps``, ``ppo``).
        protagonist: The protagonist PPO agent, on an env built by :func:`make_role_env`.
        train_set: The dataset's training split (initial states of the adversary's env).
    """

    def __init__(self, cfg: CarFollowingConfig, protagonist: PPO, train_set: ScenarioSet) -> None:
        env = make_role_env(cfg, train_set, seed=cfg.seed + 1, role="adversary")
        super().__init__(cfg, protagonist, env)

    def generators(self) -> dict[str, np.random.Generator]:
        """The adversary env's Generator (its state goes into checkpoints)."""
        return {"adversary_env": env_generator(self.env)}

    def keep_generators(self) -> None:
        """Keep the restored Generator state through the reseed ``PPO.load`` schedules."""
        keep_generator(self.env)


def make_role_env(
    cfg: CarFollowingConfig, scenarios: ScenarioSet, *, seed: int, role: str
) -> VecEnv:
    """A RARL env for ``role``: ``VecMonitor(InputControlledVecEnv(CarFollowingVecEnv))``.

    The adversary's one input is ``a_lead`` in ``rarl.accel_bounds``; the native VecEnv takes
    it through ``set_next_inputs``. The monitor sits outside, so the adversary's episode
    statistics show its own reward -r.
    """
    base = make_vec_env(cfg, scenarios, seed=seed)
    assert isinstance(base, VecMonitor)
    inputs = {"a_lead": cfg.rarl.accel_bounds}
    return VecMonitor(rarl.InputControlledVecEnv(base.venv, inputs, role))
