"""frarl: falsification-based robust adversarial RL on car-following environments.

Importing the package registers the gymnasium environments (the STYLE's longer names are
aliases of the same environments)::

    frarl/BA-v0    frarl/BrakingAssist-v0             braking assistance, reward eq. (13)
    frarl/ACC-v0   frarl/AdaptiveCruiseControl-v0     adaptive cruise control, reward eq. (14)

``gymnasium.make("frarl:frarl/ACC-v0")`` imports this package first.

The library API: ``frarl.train(config, out)`` (PPO, RARL or FRARL, resumable) and
``frarl.evaluate(policy, scenarios)`` (the paper's metrics in one batched rollout); both load
torch and stable-baselines3 on first use, so importing frarl for its scenarios stays light.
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


def _register_envs() -> None:
    """Register :data:`ENV_IDS` with gymnasium (skipped when gymnasium is not installed)."""
    try:
        import gymnasium
    except ImportError:  # the scenario and simulator modules work without the rl extra
        return
    from frarl.envs.dynamics import DEFAULT_PARAMS

    for env_id, system in ENV_IDS.items():
        if env_id not in gymnasium.registry:  # re-import must not warn "overriding"
            gymnasium.register(
                id=env_id,
                entry_point="frarl.envs.car_following:CarFollowingEnv",
                max_episode_steps=DEFAULT_PARAMS.max_steps,
                kwargs={"system": system},
            )


_register_envs()

_LAZY_MEMBERS = {"evaluate": "frarl.evaluation", "train": "frarl.training"}


def __getattr__(name: str) -> object:
    """Import :func:`train` / :func:`evaluate` on first access."""
    if name not in _LAZY_MEMBERS:
        raise AttributeError(f"module 'frarl' has no attribute '{name}'")
    value = getattr(importlib.import_module(_LAZY_MEMBERS[name]), name)
    globals()[name] = value
    return value


__all__ = ["ENV_IDS", "__version__", "evaluate", "train"]
