"""Training: PPO, RARL and FRARL runs with configs, checkpoints/resume, and post-run commands.

Example::

    from frarl.training import evaluate_run, load_config, train

    run = train(load_config("configs/ba_frarl.yaml"), "runs/ba_frarl")
    print(evaluate_run(run, "test")["collision_rate"])
"""

from frarl.training.config import TrainConfig, config_from_dict, load_config, save_config
from frarl.training.post import evaluate_run, falsify_run
from frarl.training.trainer import Trainer, resume, train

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
