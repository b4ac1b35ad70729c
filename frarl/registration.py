"""The built-in clients the core knows by name only: entry points, resolved when used.

The core (``frarl`` outside :mod:`frarl.car_following` and :mod:`frarl.examples`) imports no
client; what it needs of one before importing it is here, as plain data, the way gymnasium's
registry holds ``"module:Class"`` strings until ``gymnasium.make``:

- the gymnasium ids and their entry points (registered by ``import frarl``, so
  ``gymnasium.make("frarl:frarl/BA-v0")`` works) and the car-following episode length
  :data:`CAR_FOLLOWING_MAX_STEPS` (gymnasium's ``TimeLimit`` needs it at registration);
- the systems a run config may name (``system: ba|acc``), the one a config that names no
  ``env.id`` is on (:data:`DEFAULT_SYSTEM`), and the entry points of each one's config class
  (:data:`SYSTEM_CONFIGS`: a :class:`frarl.training.config.TrainConfig` subclass with its
  keys and checks) and :class:`frarl.training.world.World` (its trainer, evaluation and
  falsification problem);
- the modules of the options each client adds to ``frarl evaluate`` / ``frarl falsify``
  (:data:`WORLD_OPTIONS`, :mod:`frarl.world_options`).

The car-following client reads :data:`CAR_FOLLOWING_MAX_STEPS` and :data:`STANDSTILL_MODES`
(``env.standstill``'s values) from here: one definition for its simulator, config and World.
Registering here rather than letting the client register itself
on import keeps ``import frarl`` from importing the client, yet makes the ids exist before
anyone asks for them.
"""

from __future__ import annotations

import importlib
from typing import Any

from mtlfalsify.errors import ConfigError, did_you_mean

#: Registered car-following environment id -> system name (the STYLE's longer names alias).
ENV_IDS: dict[str, str] = {
    "frarl/BA-v0": "ba",
    "frarl/BrakingAssist-v0": "ba",
    "frarl/ACC-v0": "acc",
    "frarl/AdaptiveCruiseControl-v0": "acc",
}

#: The gymnasium entry point of every :data:`ENV_IDS` id (``kwargs={"system": ...}``).
CAR_FOLLOWING_ENTRY_POINT = "frarl.car_following.envs.car_following:CarFollowingEnv"

#: Steps of a car-following episode (500 steps of 0.04 s = 20 s, the paper's lane).
CAR_FOLLOWING_MAX_STEPS = 500

#: What braking at v_ego = 0 does in the car-following world (``env.standstill``).
STANDSTILL_MODES: tuple[str, ...] = ("reverse", "hold")

#: Registered ids of the worked examples (not car following) -> entry point.
EXAMPLE_IDS: dict[str, str] = {
    "frarl/Pendulum-v0": "frarl.examples.pendulum:GustyPendulumEnv",
    "frarl/SmoothPendulum-v0": "frarl.examples.pendulum:GustyPendulumEnv",
    "frarl/LaneKeeping-v0": "frarl.examples.lane_keeping:LaneKeepingEnv",
    "frarl/Quadrotor-v0": "frarl.examples.quadrotor:QuadrotorEnv",
}

#: Constructor keywords of the :data:`EXAMPLE_IDS` that are not their class's defaults.
EXAMPLE_KWARGS: dict[str, dict[str, Any]] = {"frarl/SmoothPendulum-v0": {"rate_penalty": 0.025}}

#: Steps of an example episode.
EXAMPLE_MAX_STEPS = 100

#: The system of a config that names neither ``system`` nor ``env.id`` (the paper's first).
DEFAULT_SYSTEM = "ba"

#: System name of a run config (``system:``) -> entry point of its config class.
SYSTEM_CONFIGS: dict[str, str] = {
    "ba": "frarl.car_following.training.config:CarFollowingConfig",
    "acc": "frarl.car_following.training.config:CarFollowingConfig",
}

#: System name of a run config (``system:``) -> entry point of its World.
SYSTEM_WORLDS: dict[str, str] = {
    "ba": "frarl.car_following.training.world:CarFollowingWorld",
    "acc": "frarl.car_following.training.world:CarFollowingWorld",
}

#: System name -> entry point of how ``frarl report`` shows its runs
#: (a :class:`frarl.reporting.ReportKind`).
SYSTEM_REPORTS: dict[str, str] = {
    "ba": "frarl.car_following.report:REPORT",
    "acc": "frarl.car_following.report:REPORT",
}

#: Entry points of each client's :class:`frarl.world_options.WorldOption` tuple.
WORLD_OPTIONS: tuple[str, ...] = ("frarl.car_following.cli_options:OPTIONS",)


def register_envs() -> None:
    """Register :data:`ENV_IDS` and :data:`EXAMPLE_IDS` with gymnasium (if it is installed).

    Nothing is imported: gymnasium resolves an entry point at ``make``.
    """
    try:
        import gymnasium
    except ImportError:  # the scenario and simulator modules work without the rl extra
        return
    for env_id, system in ENV_IDS.items():
        if env_id not in gymnasium.registry:  # re-import must not warn "overriding"
            gymnasium.register(
                id=env_id,
                entry_point=CAR_FOLLOWING_ENTRY_POINT,
                max_episode_steps=CAR_FOLLOWING_MAX_STEPS,
                kwargs={"system": system},
            )
    for env_id, entry_point in EXAMPLE_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=EXAMPLE_MAX_STEPS,
                kwargs=EXAMPLE_KWARGS.get(env_id, {}),
            )


def load_entry_point(entry_point: str) -> Any:
    """The object a ``"module:name"`` string names (the module is imported now)."""
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def system_config(system: str) -> Any:
    """The config class of built-in system ``system`` (:data:`SYSTEM_CONFIGS`), imported now.

    Raises:
        KeyError: If ``system`` is not a built-in system (the config checks name it first).
        ImportError: If the system's client cannot be imported.
    """
    return load_entry_point(SYSTEM_CONFIGS[system])


def system_world(system: str) -> Any:
    """The World of a built-in system (:data:`SYSTEM_WORLDS`), imported on first use.

    Raises:
        ConfigError: If ``system`` is not a built-in system (with the closest name).
    """
    if system not in SYSTEM_WORLDS:
        raise ConfigError(
            f"system: unknown system {system!r}{did_you_mean(system, SYSTEM_WORLDS)} "
            f"(one of {', '.join(SYSTEM_WORLDS)}, or a scenario env via env.id)"
        )
    return load_entry_point(SYSTEM_WORLDS[system])()
