"""The car-following World: what a ``system: ba|acc`` run trains and is tested on.

:class:`CarFollowingWorld` specialises the core's :class:`frarl.training.world.World`: its
trainer (:class:`~frarl.car_following.training.trainer.CarFollowingTrainer`), the policy's
spaces (Table I's observation, the one normalised acceleration), the shielded baseline
(:func:`frarl.car_following.shield.shielded`), the other standstill world (issue 12), the
batched closed loop with the system's spec and the named search spaces
(:data:`frarl.car_following.training.envs.SPACES`), and the paper's metrics on the ``test`` and
``random`` scenario sets. :data:`frarl.registration.SYSTEM_WORLDS` names it for both systems.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from frarl.car_following.cli_options import OPTIONS
from frarl.registration import STANDSTILL_MODES
from frarl.training.config import TrainConfig
from frarl.training.world import World
from mtlfalsify.errors import ConfigError
from mtlfalsify.spec import Spec


def evaluation_name(
    cfg: TrainConfig, scenarios: str, standstill: str | None = None, shield: bool = False
) -> str:
    """The name a car-following run's full-set metrics are saved under.

    ``<scenarios>`` in the run's own world (``cfg``'s ``env.standstill``; ``standstill`` None
    or the same), else ``<scenarios>_<standstill>``; ``_shield`` appended for the shielded
    policy: ``evaluation/<name>.json`` in the run folder.
    """
    own = standstill in (None, cfg.env.standstill)
    name = scenarios if own else f"{scenarios}_{standstill}"
    return f"{name}_shield" if shield else name


class CarFollowingWorld(World):
    """A car-following run (``system: ba|acc``) on the native batched simulator."""

    cli_options = OPTIONS

    def trainer(self) -> type:
        """:class:`frarl.car_following.training.trainer.CarFollowingTrainer`."""
        from frarl.car_following.training.trainer import CarFollowingTrainer

        return CarFollowingTrainer

    def evaluation_sets(self, cfg: TrainConfig) -> tuple[str, ...]:
        """``test`` and ``random`` (the paper's two evaluation sets)."""
        return ("test", "random")

    def load_policy(self, path: str | Path, cfg: TrainConfig) -> Any:
        """The PPO agent at ``path`` with the car-following spaces, loaded without unpickling.

        Raises:
            ConfigError: If the file cannot be loaded.
        """
        from frarl.car_following.envs.car_following import action_space, observation_space
        from frarl.training.ppo import load_ppo
        from frarl.training.run_policy import check_policy_file

        check_policy_file(path)
        spaces = (observation_space(), action_space())
        return load_ppo(path, cfg.ppo, None, device=cfg.ppo.device, spaces=spaces)

    def policy(self, cfg: TrainConfig, model: Any, options: Mapping[str, Any] | None = None) -> Any:
        """The run's policy, or with ``shield`` its deterministic policy behind the shield.

        The shield of :func:`frarl.car_following.shield.shielded` uses the run's world
        constants (:func:`~frarl.car_following.training.envs.world_params`): a labelled
        baseline (issue 12), never FRARL's own numbers.
        """
        if not (options or {}).get("shield", False):
            return model
        from frarl.car_following.shield import shielded
        from frarl.car_following.training.envs import world_params

        return shielded(model, params=world_params(cfg.env))

    def run_label(self, cfg: TrainConfig) -> str:
        """The run in a refusal of an option (``system ba``)."""
        return f"system {cfg.system}"

    def with_options(self, cfg: TrainConfig, options: Mapping[str, Any]) -> TrainConfig:
        """``cfg`` with ``standstill`` replacing ``env.standstill``: the policy in that world.

        Raises:
            ConfigError: On an option of no car-following run, or an unknown standstill model.
        """
        cfg = super().with_options(cfg, options)
        standstill = options.get("standstill")
        if standstill is None:
            return cfg
        if standstill not in STANDSTILL_MODES:
            raise ConfigError(
                f"--standstill must be one of {', '.join(STANDSTILL_MODES)}, got {standstill!r}"
            )
        return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, standstill=standstill))

    def falsification_folder(self, run: Any, options: Mapping[str, Any]) -> Path:
        """The run's ``falsification/``, or ``falsification_shield/`` for the shielded policy."""
        folder: Path = run.falsification_dir
        return run.root / "falsification_shield" if options.get("shield", False) else folder

    def falsification_problem(
        self, cfg: TrainConfig, model: Any, options: Mapping[str, Any] | None = None
    ) -> tuple[Any, Spec, Any]:
        """The batched closed loop, the system's spec and the search space ``space`` names.

        Raises:
            ConfigError: On an unknown space name.
        """
        from frarl.car_following.training.envs import (
            closed_loop_system,
            search_space,
            spec_for,
            world_params,
        )

        policy = self.policy(cfg, model, options)
        return (
            closed_loop_system(policy, cfg.system, world_params(cfg.env)),
            spec_for(cfg),
            search_space(cfg.falsification, (options or {}).get("space", "train")),
        )

    def evaluate(
        self,
        cfg: TrainConfig,
        model: Any,
        scenarios: str,
        *,
        n: int | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """The paper's metrics on ``test`` or ``random`` (a fixed subset of ``n`` if given).

        The metrics record the standstill world and, for the shielded policy,
        ``"shield": true``.
        """
        from frarl.car_following.evaluation import evaluate
        from frarl.car_following.training.data import fixed_subset, scenario_set
        from frarl.car_following.training.envs import world_params

        policy = self.policy(cfg, model, options)
        data = fixed_subset(scenario_set(cfg.env, scenarios), n, cfg.evaluation.seed)
        params = world_params(cfg.env)
        metrics = evaluate(policy, data, system=cfg.system, name=scenarios, params=params)
        extra = {"shield": True} if (options or {}).get("shield", False) else {}
        return {**metrics.to_dict(), "standstill": params.standstill, **extra}

    def evaluation_name(
        self, cfg: TrainConfig, scenarios: str, options: Mapping[str, Any] | None = None
    ) -> str:
        """:func:`evaluation_name`: the world and the shield in the name."""
        options = options or {}
        return evaluation_name(
            cfg, scenarios, options.get("standstill"), options.get("shield", False)
        )

    def summary_fields(
        self, cfg: TrainConfig, options: Mapping[str, Any] | None = None
    ) -> dict[str, Any]:
        """The space, the standstill model and (shielded) ``"shield": true`` of a summary."""
        options = options or {}
        shield = {"shield": True} if options.get("shield", False) else {}
        return {"space": options.get("space", "train"), "standstill": cfg.env.standstill, **shield}

    def metrics_line(self, scenarios: str, metrics: Mapping[str, Any]) -> str:
        """The paper's metrics in a line: collisions, reversing, reward, safe-distance steps."""
        m = metrics
        return (
            f"{scenarios:>6}: {m['n_episodes']} episodes, collisions "
            f"{100 * m['collision_rate']:.3f}%, reverse {100 * m['reverse_rate']:.3f}%, mean "
            f"reward {m['mean_reward']:.4f}, safe-distance violations "
            f"{m['mean_safe_distance_violations']:.2f} steps/episode"
        )
