"""``init_model``: start a run from a saved policy's weights (issue 12's fine-tuning phase).

The new run keeps its own config (PPO settings, schedule, seed); only the network weights
(policy, value and log-std) are copied from the ``model.zip``, through the same loader as
``frarl evaluate`` (:func:`frarl.training.ppo.load_ppo`). The step counter starts at 0.
``{seed}`` in the path is replaced by the run's seed, so one config fine-tunes every seed of a
study (``results/study/runs/ba_frarl/seed_{seed}/model.zip``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from frarl.training.config import TrainConfig
from frarl.training.ppo import load_ppo
from frarl.training.run_policy import check_policy_file
from mtlfalsify.errors import ConfigError


def initial_model_path(cfg: TrainConfig) -> Path:
    """``cfg.init_model`` with ``{seed}`` replaced by the run's seed."""
    assert cfg.init_model is not None
    return Path(cfg.init_model.replace("{seed}", str(cfg.seed)))


def load_initial_weights(model: Any, cfg: TrainConfig) -> None:
    """Copy ``cfg.init_model``'s network weights into ``model`` (a fresh PPO agent).

    Raises:
        ConfigError: If the file is missing, damaged (:func:`check_policy_file`) or its
            network does not fit the run's.
    """
    assert cfg.init_model is not None
    path = initial_model_path(cfg)
    if not path.is_file():
        raise ConfigError(f"init_model: {path} is not a file (a run's model.zip)")
    check_policy_file(path)  # an absurd n_steps would exhaust memory while loading
    spaces = (model.observation_space, model.action_space)  # the run's own env's
    source = load_ppo(path, cfg.ppo, None, device=cfg.ppo.device, spaces=spaces)
    try:
        model.policy.load_state_dict(source.policy.state_dict())
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise ConfigError(f"init_model: {path} does not fit the run's network: {first}") from None
