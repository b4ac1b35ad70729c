"""Training: PPO, RARL and FRARL runs with configs, checkpoints/resume, and post-run commands.

Example::

    from frarl.training import evaluate_run, load_config, train

    run = train(load_config("configs/ba_frarl.yaml"), "runs/ba_frarl")
    print(evaluate_run(run, "test")["collision_rate"])

The members are imported on first access, so a client (``frarl.car_following.training``)
can import the config schema without pulling in the trainer and the post-run commands.
"""

from __future__ import annotations

import importlib

_LAZY_MEMBERS = {
    "TrainConfig": "frarl.training.config",
    "config_from_dict": "frarl.training.config",
    "load_config": "frarl.training.config",
    "save_config": "frarl.training.config",
    "evaluate_run": "frarl.training.post",
    "falsify_run": "frarl.training.post",
    "Trainer": "frarl.training.trainer",
    "resume": "frarl.training.trainer",
    "train": "frarl.training.trainer",
}


def __getattr__(name: str) -> object:
    """Import the members of :data:`_LAZY_MEMBERS` on first access."""
    if name not in _LAZY_MEMBERS:
        raise AttributeError(f"module 'frarl.training' has no attribute '{name}'")
    value = getattr(importlib.import_module(_LAZY_MEMBERS[name]), name)
    globals()[name] = value
    return value


__all__ = [
    "TrainConfig",
    "Trainer",
    "config_from_dict",
    "evaluate_run",
    "falsify_run",
    "load_config",
    "resume",
    "save_config",
    "train",
]
