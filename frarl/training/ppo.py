"""SB3 PPO as the paper configures it: a shared 64x64 tanh actor-critic network.

The paper ("Baseline Model") uses OpenAI Baselines' PPO with a *shared* policy/value network
(Baselines' ``value_network='shared'``): one MLP trunk feeds both the Gaussian action head and
the value head, so the loss ``L^{CLIP+VF}`` of eq. (16) trains the trunk jointly. SB3 >= 1.8
removed shared layers from ``net_arch``; we recover exactly that architecture by making the
trunk SB3's (shared) *features extractor* and leaving ``net_arch=dict(pi=[], vf=[])``, so the
heads sit directly on the shared features. ``shared_network: false`` gives SB3's default
separate trunks (``net_arch=dict(pi=[64, 64], vf=[64, 64])``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from frarl.training.config import PPOConfig

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def use_one_torch_thread() -> None:
    """Pin torch to one intra-op thread for this process.

    With the default (one thread per core) a 64x64 MLP update spends its time in thread
    synchronisation, and on a 2-core machine with the other core busy PPO updates ran up to
    13x slower; parallelism belongs to processes (the sweep), not to torch.
    """
    torch.set_num_threads(1)


class SharedMlp(BaseFeaturesExtractor):
    """The shared trunk: ``h_k = act(W_k h_{k-1} + b_k)`` for each hidden size, ``h_0 = obs``.

    Args:
        observation_space: A flat Box space.
        hidden_sizes: Widths of the hidden layers (the paper: 64, 64).
        activation: ``tanh`` (the paper) or ``relu``.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        hidden_sizes: tuple[int, ...] = (64, 64),
        activation: str = "tanh",
    ) -> None:
        super().__init__(observation_space, features_dim=hidden_sizes[-1])
        layers: list[nn.Module] = []
        width = int(observation_space.shape[0])
        for size in hidden_sizes:
            layers += [nn.Linear(width, size), ACTIVATIONS[activation]()]
            width = size
        self.trunk = nn.Sequential(*layers)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Return the shared features of a batch of observations."""
        return self.trunk(observations)


def policy_kwargs(cfg: PPOConfig) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` for the shared or separate 64x64 architecture of ``cfg``."""
    common = {
        "activation_fn": ACTIVATIONS[cfg.activation],
        "log_std_init": cfg.log_std_init,
        "ortho_init": cfg.ortho_init,
    }
    if cfg.shared_network:
        return {
            **common,
            "features_extractor_class": SharedMlp,
            "features_extractor_kwargs": {
                "hidden_sizes": tuple(cfg.hidden_sizes),
                "activation": cfg.activation,
            },
            "net_arch": {"pi": [], "vf": []},
        }
    return {**common, "net_arch": {"pi": list(cfg.hidden_sizes), "vf": list(cfg.hidden_sizes)}}


def make_ppo(cfg: PPOConfig, env: VecEnv, *, seed: int, tensorboard_log: str | None = None) -> PPO:
    """Build an SB3 PPO agent with every hyper-parameter taken from ``cfg``.

    Args:
        cfg: PPO hyper-parameters.
        env: The (native batched) VecEnv it trains on.
        seed: Seed of torch, numpy and the env.
        tensorboard_log: Folder for TensorBoard files, or None.
    """
    use_one_torch_thread()
    return PPO(
        "MlpPolicy",
        env,
        learning_rate=cfg.learning_rate,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        normalize_advantage=cfg.normalize_advantage,
        policy_kwargs=policy_kwargs(cfg),
        tensorboard_log=tensorboard_log,
        device=cfg.device,
        seed=seed,
        verbose=0,
    )


def load_ppo(path: str, env: VecEnv | None, *, device: str = "cpu") -> PPO:
    """Load a saved PPO agent (policy and Adam state) onto ``env``."""
    use_one_torch_thread()
    return PPO.load(path, env=env, device=device)
