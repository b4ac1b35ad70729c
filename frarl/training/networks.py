"""The paper's shared actor-critic trunk, as an SB3 features extractor.

:class:`SharedMlp` is the trunk of OpenAI Baselines' ``value_network='shared'`` policy that
:func:`frarl.training.ppo.policy_kwargs` builds; :class:`frarl.training.fast_ppo.FastPPO`
reads its layers to write their gradients out.
"""

from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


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
