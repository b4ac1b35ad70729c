"""Gradient clipping and Adam on one flat buffer of which the parameters are views.

:class:`FlatAdam` runs :class:`frarl.training.fast_ppo.FastPPO`'s optimizer step: the update
of ``torch.optim.Adam`` (one element-wise pass over all parameters instead of a loop over
them) on buffers that the policy's parameters and the optimizer's state tensors view, so
``state_dict()``, SB3's checkpoints and resumes see the usual tensors.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from mtlfalsify.errors import ConfigError

#: Every tensor starts at a multiple of 16 float32s (64 bytes) of the buffer, as torch's own
#: allocations do: MKL's small products round differently with their operands' alignment, so
#: a parameter must sit on the same alignment whether or not it has been flattened yet (a
#: resumed RARL adversary acts before its first update; it must act as the uninterrupted one).
_ALIGN_FLOATS = 16


class FlatBuffer:
    """Tensors laid end to end in one float32 buffer, each a 64-byte aligned view of it.

    The gaps between them hold zeros (zero gradient, zero moments: Adam leaves them zero).

    Args:
        params: The tensors, in the order of the optimizer's parameter group.
    """

    def __init__(self, params: list[torch.Tensor]) -> None:
        self.params = params
        self.offsets: list[int] = []
        end = 0
        for p in params:
            start = -(-end // _ALIGN_FLOATS) * _ALIGN_FLOATS
            self.offsets.append(start)
            end = start + p.numel()
        self.size = end

    def new(
        self, parts: list[torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """A flat tensor holding ``parts`` (zeros if None) and its views shaped as the params."""
        flat = torch.zeros(self.size, dtype=torch.float32)  # torch aligns it to 64 bytes
        views = [
            flat[start : start + p.numel()].view_as(p)
            for start, p in zip(self.offsets, self.params, strict=True)
        ]
        if parts is not None:
            for view, part in zip(views, parts, strict=True):
                view.copy_(part.detach())
        return flat, views


class FlatAdam:
    """Gradient clipping and one Adam step on the policy's parameters held in one flat buffer.

    Each parameter ``p`` becomes a view of one contiguous tensor, and so do Adam's moments in
    ``optimizer.state[p]`` (the step count is one tensor all of them share), so the policy,
    ``optimizer.state_dict()`` and SB3's checkpoints see the usual tensors. With the gradient
    ``g`` (all parameters, flat):

        g <- g * min(c / (||g||_2 + 1e-6), 1)                  (``clip_grad_norm_``)
        m <- m + (1 - b1) (g - m),  v <- b2 v + (1 - b2) g^2,  t <- t + 1
        p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)

    (Kingma & Ba 2015, Algorithm 1, in ``torch.optim.Adam``'s arrangement).

    Args:
        policy: The policy; its parameters are re-pointed at the flat buffer.
        optimizer: ``policy.optimizer``, a plain ``torch.optim.Adam`` with one group whose
            state is empty or has every parameter at the same step.

    Raises:
        ConfigError: If Adam's state has parameters at different step counts.
    """

    def __init__(self, policy: nn.Module, optimizer: torch.optim.Optimizer) -> None:
        self.policy, self.optimizer = policy, optimizer
        self.group = optimizer.param_groups[0]
        self.params: list[torch.Tensor] = list(self.group["params"])
        layout = FlatBuffer(self.params)
        states = [optimizer.state.get(p) or {} for p in self.params]
        steps = {float(s["step"]) for s in states if s}
        if len(steps) > 1 or (steps and not all(states)):
            raise ConfigError("Adam's state has parameters at different step counts")
        self.step = torch.tensor(steps.pop() if steps else 0.0, dtype=torch.float32)
        flat, views = layout.new(self.params)
        with torch.no_grad():
            for p, view in zip(self.params, views, strict=True):
                p.data = view
        moments = {
            name: layout.new([s[name] for s in states] if all(states) else None)
            for name in ("exp_avg", "exp_avg_sq")
        }
        for i, p in enumerate(self.params):
            optimizer.state[p] = {"step": self.step, **{k: v[1][i] for k, v in moments.items()}}
        grad, grad_views = layout.new()
        self.p, self.g = flat.numpy(), grad.numpy()
        self.m, self.v = moments["exp_avg"][0].numpy(), moments["exp_avg_sq"][0].numpy()
        self.t = self.step.numpy()
        self.grads = {id(p): view.numpy() for p, view in zip(self.params, grad_views, strict=True)}
        self.tmp = np.empty_like(self.p)
        self._addresses = self._current()

    def _current(self) -> list[int]:
        state = self.optimizer.state
        return [
            ptr
            for p in self.params
            for ptr in (
                p.data_ptr(),
                state[p]["exp_avg"].data_ptr(),
                state[p]["exp_avg_sq"].data_ptr(),
            )
        ]

    def intact(self, policy: nn.Module) -> bool:
        """Whether ``policy``'s parameters and Adam's state are still this buffer's views.

        Loading a checkpoint replaces Adam's state tensors (and ``PPO.load`` the policy);
        the caller then builds a new ``FlatAdam``, which adopts the loaded values.
        """
        optimizer = getattr(policy, "optimizer", None)
        if policy is not self.policy or optimizer is not self.optimizer:
            return False
        if list(self.group["params"]) != self.params or optimizer.param_groups[0] is not self.group:
            return False
        state = optimizer.state
        if any(state.get(p, {}).get("step") is not self.step for p in self.params):
            return False
        return self._current() == self._addresses

    def grad(self, param: torch.Tensor) -> np.ndarray:
        """The numpy view of the flat gradient buffer that holds ``param``'s gradient."""
        return self.grads[id(param)]

    def apply(self, max_grad_norm: float) -> None:
        """Clip the gradient buffer to ``max_grad_norm`` and take one Adam step with it."""
        g, m, v, tmp = self.g, self.m, self.v, self.tmp
        # numpy's pairwise sum, not BLAS's dot: the same sum in every process and thread count
        norm = math.sqrt(float(np.square(g, out=tmp).sum(dtype=np.float64)))
        coef = min(max_grad_norm / (norm + 1e-6), 1.0)
        if coef < 1.0:
            g *= np.float32(coef)
        beta1, beta2 = self.group["betas"]
        self.t += 1
        t = float(self.t)
        np.subtract(g, m, out=tmp)
        tmp *= np.float32(1 - beta1)
        m += tmp
        v *= np.float32(beta2)
        np.multiply(g, g, out=tmp)
        tmp *= np.float32(1 - beta2)
        v += tmp
        np.sqrt(v, out=tmp)
        tmp *= np.float32(1 / math.sqrt(1 - beta2**t))
        tmp += np.float32(self.group["eps"])
        np.divide(m, tmp, out=tmp)
        tmp *= np.float32(self.group["lr"] / (1 - beta1**t))
        self.p -= tmp
