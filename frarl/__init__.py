"""frarl: falsification-based robust adversarial RL on car-following environments.

Importing the package registers the gymnasium environments (the STYLE's longer names are
aliases of the same environments)::

    frarl/BA-v0    frarl/BrakingAssist-v0             braking assistance, reward eq. (13)
    frarl/ACC-v0   frarl/AdaptiveCruiseControl-v0     adaptive cruise control, reward eq. (14)
    frarl/Pendulum-v0                                 a gusty inverted pendulum (an example)

``gymnasium.make("frarl:frarl/ACC-v0")`` imports this package first.

The library API: ``frarl.train(config, out)`` (PPO, RARL or FRARL, resumable) and
``frarl.evaluate(policy, scenarios)`` (the paper's metrics in one batched rollout); both load
torch and stable-baselines3 on first use, so importing frarl for its scenarios stays light.

FRARL on any environment (docs/frarl_library.md): ``frarl.FrarlCallback`` (an SB3 callback),
``frarl.ScenarioWrapper`` (the training envs' side), ``frarl.check_scenario_env`` (the checks
the callback runs before the first step), ``frarl.evaluate_policy`` and
``frarl.falsify_policy`` (a model trained with the Python API, in the closed loop the callback
falsifies) and ``frarl.rarl`` (the RARL baseline).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Registered environment id -> system name.
ENV_IDS: dict[str, str] = {
    "frarl/BA-v0": "ba",
    "frarl/BrakingAssist-v0": "ba",
    "frarl/ACC-v0": "acc",
    "frarl/AdaptiveCruiseControl-v0": "acc",
}


#: Registered ids of the worked examples (not car following) -> entry point.
EXAMPLE_IDS: dict[str, str] = {
    "frarl/Pendulum-v0": "frarl.examples.pendulum:GustyPendulumEnv",
    "frarl/LaneKeeping-v0": "frarl.examples.lane_keeping:LaneKeepingEnv",
}


def _register_envs() -> None:
    """Register :data:`ENV_IDS` with gymnasium (skipped when gymnasium is not installed)."""
    try:
        import gymnasium
    except ImportError:  # the scenario and simulator modules work without the rl extra
        return
    from frarl.car_following.envs.dynamics import DEFAULT_PARAMS

    for env_id, system in ENV_IDS.items():
        if env_id not in gymnasium.registry:  # re-import must not warn "overriding"
            gymnasium.register(
                id=env_id,
                entry_point="frarl.car_following.envs.car_following:CarFollowingEnv",
                max_episode_steps=DEFAULT_PARAMS.max_steps,
                kwargs={"system": system},
            )
    for env_id, entry_point in EXAMPLE_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=100)


_register_envs()

_LAZY_MEMBERS = {
    "evaluate": "frarl.car_following.evaluation",
    "train": "frarl.training",
    "FrarlCallback": "frarl.callback",
    "ScenarioWrapper": "frarl.scenario_env",
    "ScenarioEnvError": "frarl.env_checker",
    "check_scenario_env": "frarl.env_checker",
    "evaluate_policy": "frarl.counterexamples",
    "falsify_policy": "frarl.counterexamples",
}


def __getattr__(name: str) -> object:
    """Import the members of :data:`_LAZY_MEMBERS` (and :mod:`frarl.rarl`) on first access."""
    if name == "rarl":  # the module frarl.rarl (RARL for any scenario env)
        return importlib.import_module("frarl.rarl")
    if name not in _LAZY_MEMBERS:
        raise AttributeError(f"module 'frarl' has no attribute '{name}'")
    value = getattr(importlib.import_module(_LAZY_MEMBERS[name]), name)
    globals()[name] = value
    return value


__all__ = [
    "ENV_IDS",
    "EXAMPLE_IDS",
    "FrarlCallback",
    "ScenarioEnvError",
    "ScenarioWrapper",
    "__version__",
    "check_scenario_env",
    "evaluate",
    "evaluate_policy",
    "falsify_policy",
    "rarl",
    "train",
]
