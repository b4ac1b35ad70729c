"""frarl: falsification-based robust adversarial RL, on any scenario env and on car following.

Importing the package registers the gymnasium environments (the STYLE's longer names are
aliases of the same environments)::

    frarl/BA-v0    frarl/BrakingAssist-v0             braking assistance, reward eq. (13)
    frarl/ACC-v0   frarl/AdaptiveCruiseControl-v0     adaptive cruise control, reward eq. (14)
    frarl/Pendulum-v0                                 a gusty inverted pendulum (an example)
    frarl/SmoothPendulum-v0                           the same, its reward pricing torque changes
    frarl/LaneKeeping-v0                              lane keeping in bends and crosswind (example)
    frarl/Quadrotor-v0                                a quadrotor holding station in wind (example)

``gymnasium.make("frarl:frarl/ACC-v0")`` imports this package first. The ids are plain
entry-point strings (:mod:`frarl.registration`): importing frarl imports none of the envs.

Two layers (docs/architecture.md): the core (every module but the two below) is generic over
any scenario env; :mod:`frarl.car_following` (the paper's study) and :mod:`frarl.examples` (the
pendulum) are its clients, and the core imports neither.

The library API: ``frarl.train(config, out)`` (PPO, RARL or FRARL, resumable, on a config's
``env.id`` or car-following ``system``) and ``frarl.evaluate(policy, scenarios)`` (the paper's
car-following metrics in one batched rollout, :mod:`frarl.car_following.evaluation`); both load
torch and stable-baselines3 on first use, so importing frarl for its scenarios stays light.

FRARL on any environment (docs/frarl_library.md): ``frarl.FrarlCallback`` (an SB3 callback),
``frarl.ScenarioWrapper`` (the training envs' side), ``frarl.check_scenario_env`` (the checks
the callback runs before the first step), ``frarl.evaluate_policy`` and
``frarl.falsify_policy`` (a model trained with the Python API, in the closed loop the callback
falsifies) and ``frarl.rarl`` (the RARL baseline).
"""

from __future__ import annotations

import importlib

from frarl import registration

__version__ = "0.1.0"

#: Registered car-following environment id -> system name (:mod:`frarl.registration`'s).
ENV_IDS = registration.ENV_IDS

#: Registered ids of the worked examples (not car following) -> entry point.
EXAMPLE_IDS = registration.EXAMPLE_IDS

registration.register_envs()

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
