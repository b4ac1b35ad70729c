"""A trained model as the batched deterministic policy that evaluation and falsification run."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy


def deterministic_policy(model: Any) -> Any:
    """A PPO agent as a batched deterministic policy ``obs (B, ...) float32 -> actions (B, m)``.

    The deterministic action of SB3's Gaussian actor-critic is the mean
    ``action_net(mlp_extractor.forward_actor(features(obs)))`` clipped to the action box;
    we compute exactly that under ``torch.no_grad`` without building the distribution object
    ``predict`` builds (a third of the evaluation time at 28,000 cars). Other models go
    through ``predict(obs, deterministic=True)``; anything without ``predict`` (a plain
    callable, e.g. a hand-written policy) is returned unchanged. The mean-action policy
    carries its actor-critic as ``actor_critic``, so a closed loop built from it can be
    differentiated (:func:`frarl.car_following.envs.differentiable.closed_loop`).
    """
    if not hasattr(model, "predict"):
        return model
    policy = getattr(model, "policy", None)
    box = getattr(policy, "action_space", None)  # a Gaussian's always is a Box
    if (
        isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and isinstance(box, spaces.Box)
    ):
        low, high = torch.as_tensor(box.low), torch.as_tensor(box.high)

        def mean_action(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
                # one extractor given: one tensor (a pair only for both trunks' extractors)
                features = cast(
                    torch.Tensor, policy.extract_features(x, policy.pi_features_extractor)
                )
                mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
                return torch.clamp(mean, low, high).numpy()

        mean_action.actor_critic = policy  # type: ignore[attr-defined]  # for gradients
        return mean_action

    def act(obs: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(obs, deterministic=True)
        return cast(np.ndarray, actions)

    return act
