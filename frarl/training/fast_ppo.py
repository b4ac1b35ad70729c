"""SB3's PPO update for MLP policies, with the gradients written out instead of autograd'ed.

SB3's ``PPO.train`` spends almost all of a paper-sized update on per-operation overhead around
a tiny network: per minibatch of 128 rows it copies six numpy slices into new tensors, builds
a validated ``torch.distributions.Normal``, records ~60 autograd nodes and walks them back,
reads five losses with ``.item()``, and runs gradient clipping and Adam as loops over the
policy's nine parameter tensors. :class:`FastPPO` overrides ``train`` and computes the same
update with a few dozen numpy operations per minibatch on one flat parameter buffer:

- the epoch's shuffled rollout comes from SB3's own ``RolloutBuffer.get()`` in one piece
  (the same ``np.random.permutation`` draw per epoch), and minibatch ``k`` is rows
  ``[k B, (k+1) B)`` of it, i.e. exactly SB3's minibatch ``indices[k B:(k+1) B]``;
- the forward pass and the gradient of SB3's loss (:meth:`FastPPO.train`) by the chain rule
  through the Linear/activation layers (:class:`Chain`), the diagonal Gaussian's
  ``log pi(a|s) = sum_j [-(a_j - mu_j)^2 / (2 sigma_j^2) - log sigma_j - log sqrt(2 pi)]`` and
  its entropy ``H = sum_j [1/2 + 1/2 log(2 pi) + log sigma_j]``, ``sigma = exp(log_std)``;
- gradient clipping to the global norm and Adam
  (:class:`frarl.training.flat_adam.FlatAdam`) once on flat buffers of
  which the policy's parameters and the optimizer's moment tensors are views, so checkpoints
  save, load and resume as before.

The rollout's policy pass runs the same numpy network (:class:`FastMlpPolicy`, with torch's
random draws); the rollout loop, GAE, schedules, saving and loading stay SB3's. Floating
point sums are ordered differently from torch's kernels, so parameters after one ``train()``
agree with SB3's to about 1e-7 rather than bit for bit; ``tests/frarl/test_fast_ppo.py``
checks that, the logged losses, the rollout pass, and the variants (``target_kl``,
``clip_range_vf``, advantage normalisation, entropy bonus, shared and separate networks, tanh
and relu) against SB3's own ``PPO.train`` and ``forward``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.utils import explained_variance
from torch import nn

from frarl.training.flat_adam import FlatAdam
from frarl.training.networks import SharedMlp
from mtlfalsify.errors import ConfigError

#: ``log sqrt(2 pi)`` and ``1/2 + 1/2 log(2 pi)``, the Gaussian's constants.
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
_ENTROPY_CONSTANT = 0.5 + 0.5 * math.log(2 * math.pi)

#: Adam settings under which FlatAdam's update is torch.optim.Adam's (anything else is refused).
_PLAIN_ADAM = {
    "weight_decay": 0.0,
    "amsgrad": False,
    "maximize": False,
    "foreach": None,
    "fused": None,
    "capturable": False,
    "differentiable": False,
    "decoupled_weight_decay": False,
}


#: Byte alignment of torch's CPU allocations (and of every matrix :func:`_mm` hands to MKL).
_ALIGNMENT = 64


def _operand(x: np.ndarray) -> torch.Tensor:
    """``x`` as a tensor at a 64-byte aligned address, with ``x``'s strides.

    MKL's products can round differently with the operands' alignment, and numpy's
    allocations land at addresses that change from process to process; so a run and its
    resume would drift apart by an ulp. An operand off the alignment is copied to an aligned
    buffer of the same layout (transposed stays transposed), so the product depends on the
    values and shapes only.
    """
    tensor = torch.from_numpy(x)
    if x.ctypes.data % _ALIGNMENT == 0:
        return tensor
    aligned = torch.empty_strided(tensor.shape, tensor.stride(), dtype=tensor.dtype)
    return aligned.copy_(tensor)


def _aligned(obs: torch.Tensor) -> torch.Tensor:
    """``obs``, or a copy of it at a 64-byte aligned address (torch's allocations are)."""
    return obs.clone() if obs.data_ptr() % _ALIGNMENT else obs


def _mm(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``a @ b`` for float32 numpy arrays, computed by torch on aligned operands (:func:`_operand`).

    numpy's bundled OpenBLAS multi-threads products of 128x64 matrices, which on a machine
    whose cores are busy costs several times the single-threaded product; torch runs them
    on the one thread :func:`frarl.training.ppo.use_one_torch_thread` leaves it. ``out``
    (a view of the flat gradient buffer) sits at an offset fixed by the parameter layout.
    """
    if out is None:
        return torch.mm(_operand(a), _operand(b)).numpy()
    torch.mm(_operand(a), _operand(b), out=torch.from_numpy(out))
    return out


@dataclass
class Chain:
    """A stack of Linear layers, each followed by the same activation (tanh or relu).

    ``h_0 = x``, ``h_k = act(h_{k-1} W_k^T + b_k)``. :meth:`backward` is the chain rule
    back through it: ``dz_k = dh_k * act'(z_k)`` (``1 - h_k^2`` for tanh, ``[h_k > 0]`` for
    relu), ``dW_k = dz_k^T h_{k-1}``, ``db_k = sum_rows dz_k``, ``dh_{k-1} = dz_k W_k``.
    """

    layers: list[nn.Linear]
    activation: str

    def forward(self, x: np.ndarray) -> list[np.ndarray]:
        """``[h_0, h_1, ..., h_L]`` for the batch ``x``."""
        hs = [x]
        for layer in self.layers:
            z = _mm(hs[-1], layer.weight.detach().numpy().T)
            z += layer.bias.detach().numpy()
            hs.append(np.tanh(z, out=z) if self.activation == "tanh" else np.maximum(z, 0, out=z))
        return hs

    def backward(
        self, hs: list[np.ndarray], dh: np.ndarray, adam: FlatAdam, input_grad: bool
    ) -> np.ndarray | None:
        """Write the layers' gradients into ``adam``'s buffer; return ``dL/dh_0`` if asked."""
        for k in range(len(self.layers), 0, -1):
            layer, h = self.layers[k - 1], hs[k]
            dz = dh * (1 - h * h) if self.activation == "tanh" else dh * (h > 0)
            _mm(dz.T, hs[k - 1], out=adam.grad(layer.weight))
            np.sum(dz, axis=0, out=adam.grad(layer.bias))
            if k > 1 or input_grad:
                dh = _mm(dz, layer.weight.detach().numpy())
        return dh if input_grad else None


_ACTIVATIONS = {nn.Tanh: "tanh", nn.ReLU: "relu"}


def _chain(modules: list[nn.Module], where: str) -> Chain:
    """The :class:`Chain` of ``[Linear, act, Linear, act, ...]`` (one activation type)."""
    layers = modules[0::2]
    acts = {type(m) for m in modules[1::2]}
    ok = (
        len(modules) % 2 == 0
        and all(type(m) is nn.Linear for m in layers)
        and len(acts) <= 1
        and acts <= set(_ACTIVATIONS)
    )
    if not ok:
        raise ConfigError(f"FastPPO supports Linear+tanh/relu stacks only; {where} is not one")
    linears = [m for m in layers if isinstance(m, nn.Linear)]
    return Chain(linears, _ACTIVATIONS[acts.pop()] if acts else "tanh")


def _extractor_modules(extractor: nn.Module, where: str) -> list[nn.Module]:
    """The layers of a features extractor: none for ``FlattenExtractor``, the MLP's for ours."""
    if type(extractor) is FlattenExtractor:
        return []
    if type(extractor) is SharedMlp:
        return list(extractor.trunk)
    raise ConfigError(f"FastPPO does not support the features extractor {where}")


@dataclass
class Network:
    """An SB3 ``MlpPolicy`` as chains and heads.

    ``trunk`` is the shared features extractor (possibly empty), ``pi`` and ``vf`` SB3's
    ``mlp_extractor`` (with the separate extractors' layers in front when those are not
    shared), then the action and value heads and the Gaussian's ``log_std``.
    """

    trunk: Chain
    pi: Chain
    vf: Chain
    action_net: nn.Linear
    value_net: nn.Linear
    log_std: torch.Tensor

    @classmethod
    def of(cls, policy: ActorCriticPolicy) -> Network:
        """Read the chains of ``policy``.

        Raises:
            ConfigError: If the policy is not an MLP actor-critic with a diagonal Gaussian
                on Box observations that are not images.
        """
        space = policy.observation_space
        if not isinstance(space, gym.spaces.Box) or is_image_space(space):
            raise ConfigError("FastPPO needs a Box (non-image) observation space")
        if type(policy.action_dist) is not DiagGaussianDistribution:
            raise ConfigError("FastPPO needs a Box action space (a diagonal Gaussian policy)")
        if type(policy).evaluate_actions is not ActorCriticPolicy.evaluate_actions:
            raise ConfigError(f"FastPPO does not support the policy {type(policy).__name__}")
        mlp = policy.mlp_extractor
        if policy.share_features_extractor:
            trunk = _extractor_modules(policy.features_extractor, "features_extractor")
            pi_pre: list[nn.Module] = []
            vf_pre: list[nn.Module] = []
        else:
            trunk = []
            pi_pre = _extractor_modules(policy.pi_features_extractor, "pi_features_extractor")
            vf_pre = _extractor_modules(policy.vf_features_extractor, "vf_features_extractor")
        action_net, value_net = policy.action_net, policy.value_net
        if type(action_net) is not nn.Linear or type(value_net) is not nn.Linear:
            raise ConfigError("FastPPO needs Linear action and value heads")
        return cls(
            trunk=_chain(trunk, "the features extractor"),
            pi=_chain([*pi_pre, *mlp.policy_net], "the policy network"),
            vf=_chain([*vf_pre, *mlp.value_net], "the value network"),
            action_net=action_net,
            value_net=value_net,
            log_std=policy.log_std,
        )

    def forward(self, obs: np.ndarray) -> Activations:
        """The layers' outputs, Gaussian means and values for a batch of observations."""
        h_trunk = self.trunk.forward(obs.reshape(len(obs), -1).astype(np.float32, copy=False))
        h_pi = self.pi.forward(h_trunk[-1])
        h_vf = self.vf.forward(h_trunk[-1])
        mean = _mm(h_pi[-1], self.action_net.weight.detach().numpy().T)
        mean += self.action_net.bias.detach().numpy()
        values = _mm(h_vf[-1], self.value_net.weight.detach().numpy().T)[:, 0]
        values += self.value_net.bias.detach().numpy()
        return Activations(h_trunk, h_pi, h_vf, mean, values)

    def parameters(self) -> list[torch.Tensor]:
        """Every trained tensor of the network."""
        layers = [*self.trunk.layers, *self.pi.layers, *self.vf.layers]
        layers += [self.action_net, self.value_net]
        return [self.log_std, *(t for m in layers for t in (m.weight, m.bias))]


@dataclass
class Activations:
    """A forward pass of a :class:`Network`: each chain's ``[h_0, ..., h_L]``, then the heads."""

    trunk: list[np.ndarray]
    pi: list[np.ndarray]
    vf: list[np.ndarray]
    mean: np.ndarray
    values: np.ndarray


class FastMlpPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` whose rollout pass (``forward`` without autograd) runs in numpy.

    ``forward`` samples ``a = mu + sigma * eps`` with ``eps`` drawn as
    ``torch.distributions.Normal.rsample`` draws it (``torch.empty(shape).normal_()``, the
    same numbers from torch's generator), ``log pi(a) = sum_j [-eps_j^2 / 2 - log sigma_j -
    log sqrt(2 pi)]`` and ``V(s)``, from :meth:`Network.forward` instead of a validated
    ``Normal``. With autograd on (a caller differentiating the policy) it is SB3's ``forward``.
    """

    # SB3's torch passes over observations as the env's numpy arrays lie in memory: MKL's
    # small products round differently with the alignment, so a run and its resume would
    # drift apart by an ulp (see _operand). Each entry point reads an aligned copy instead.

    def extract_features(  # type: ignore[override]
        self, obs: torch.Tensor, features_extractor: BaseFeaturesExtractor | None = None
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """SB3's features (``evaluate_actions``, ``forward``) of an aligned ``obs``."""
        return super().extract_features(_aligned(obs), features_extractor)

    def get_distribution(self, obs: torch.Tensor) -> Distribution:  # type: ignore[override]
        """SB3's action distribution (``predict``) at an aligned ``obs``."""
        return super().get_distribution(_aligned(obs))

    def predict_values(self, obs: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        """SB3's value estimate (the rollout's bootstrap values) at an aligned ``obs``."""
        return super().predict_values(_aligned(obs))

    def forward(
        self, obs: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Actions, values and log-probabilities of a batch of observations (SB3's contract)."""
        if torch.is_grad_enabled():
            return super().forward(obs, deterministic)
        out = Network.of(self).forward(obs.numpy())
        log_std = self.log_std.detach().numpy()
        if deterministic:
            actions, eps = out.mean, np.zeros_like(out.mean)
        else:
            eps = torch.empty(out.mean.shape).normal_().numpy()
            actions = out.mean + eps * np.exp(log_std)
        log_prob = np.sum(-0.5 * eps * eps - log_std - np.float32(_LOG_SQRT_2PI), axis=1)
        return (
            torch.from_numpy(actions.reshape((-1, *(self.action_space.shape or ())))),
            torch.from_numpy(out.values[:, None]),
            torch.from_numpy(log_prob),
        )


@dataclass
class Losses:
    """One minibatch's logged quantities, as SB3's ``train/*`` entries average them."""

    policy: float
    value: float
    entropy: float
    clip_fraction: float
    approx_kl: np.float32
    loss: float


class FastPPO(PPO):
    """SB3's PPO whose ``train()`` computes SB3's update with far less overhead per minibatch.

    Only ``train`` and the policy's rollout pass (:class:`FastMlpPolicy`, the ``MlpPolicy``
    alias) differ from :class:`stable_baselines3.PPO` (see the module docstring).
    It covers what :func:`frarl.training.ppo.make_ppo` builds: an ``MlpPolicy`` (SB3's own or
    the shared trunk) with tanh or relu layers and a diagonal Gaussian on Box spaces, on the
    CPU, trained by a plain ``torch.optim.Adam``. Anything else is refused at construction.

    Raises:
        ConfigError: For the refused settings above, gSDE included.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **PPO.policy_aliases,
        "MlpPolicy": FastMlpPolicy,
    }

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.use_sde:
            raise ConfigError("FastPPO does not support gSDE (use_sde=True)")
        if self.device.type != "cpu":
            raise ConfigError(
                f"FastPPO trains on the CPU only, not on {self.device} (ppo.device: cpu, the "
                "fastest for these small networks)"
            )
        optimizer = self.policy.optimizer
        if type(optimizer) is not torch.optim.Adam or len(optimizer.param_groups) != 1:
            raise ConfigError("FastPPO needs a torch.optim.Adam with one parameter group")
        group = optimizer.param_groups[0]
        other = sorted(k for k, v in _PLAIN_ADAM.items() if group.get(k, v) != v)
        if other:
            raise ConfigError(
                f"FastPPO runs the plain Adam update; drop the Adam option(s) {other}"
            )
        net = Network.of(self.policy)
        if {id(p) for p in net.parameters()} != {id(p) for p in group["params"]}:
            raise ConfigError("FastPPO needs Adam to train exactly the policy's parameters")
        self._adam: FlatAdam | None = None

    def _excluded_save_params(self) -> list[str]:
        """SB3's list plus the flat-buffer handle (rebuilt from the policy after a load)."""
        return [*super()._excluded_save_params(), "_adam"]

    def _flat_adam(self) -> FlatAdam:
        if self._adam is None or not self._adam.intact(self.policy):
            self._adam = FlatAdam(self.policy, self.policy.optimizer)
        return self._adam

    def train(self) -> None:
        """One PPO update on the rollout buffer: what SB3's ``PPO.train`` computes.

        Per minibatch of ``n`` rows, with ``r = exp(log pi(a|s) - log pi_old(a|s))`` and
        advantages ``A`` (normalised per minibatch to zero mean and unit (n-1) standard
        deviation, plus 1e-8, when ``normalize_advantage`` and ``n > 1``), SB3's loss is

            L = -mean(min(r A, clip(r, 1 - eps, 1 + eps) A))          (Schulman et al. eq. 7)
                + ent_coef * (-mean(H)) + vf_coef * mean((R - V')^2)  (eq. 9)

        with ``V' = V``, or ``V_old + clip(V - V_old, -eps_vf, eps_vf)`` under
        ``clip_range_vf``. Its gradient, as torch's ``minimum`` and ``clamp`` derive it: with
        ``s_i = 1`` where ``r_i A_i <= clip(r_i) A_i`` (else 0),
        ``dL/dlog pi_i = -s_i r_i A_i / n``; through the Gaussian
        ``dlog pi_i/dmu_ij = (a_ij - mu_ij) / sigma_j^2`` and
        ``dlog pi_i/dlog sigma_j = (a_ij - mu_ij)^2 / sigma_j^2 - 1``, the entropy adds
        ``-ent_coef`` to each ``dL/dlog sigma_j``; ``dL/dV_i = 2 vf_coef (V'_i - R_i) / n``
        where the value clip passes it (``|V - V_old| <= eps_vf``). Then the layers
        (:meth:`Chain.backward`), clipping and Adam (:class:`FlatAdam`). An epoch whose
        approximate KL ``mean((r - 1) - log r)`` exceeds ``1.5 target_kl`` stops the update
        before that minibatch's step. Logs SB3's ``train/*`` keys.
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        progress = self._current_progress_remaining
        clip_range = self.clip_range(progress)  # type: ignore[operator]
        clip_range_vf = (
            None if self.clip_range_vf is None else self.clip_range_vf(progress)  # type: ignore[operator]
        )
        adam = self._flat_adam()
        net = Network.of(self.policy)
        logged: list[Losses] = []
        epoch_kl: list[np.float32] = []
        for _ in range(self.n_epochs):
            epoch_kl = []
            data = next(self.rollout_buffer.get())  # SB3's permutation of this epoch, whole
            columns = [
                data.observations.numpy().reshape(len(data.advantages), -1),
                data.actions.numpy(),
                data.old_values.numpy(),
                data.old_log_prob.numpy(),
                data.advantages.numpy(),
                data.returns.numpy(),
            ]
            stop = False
            for start in range(0, len(data.advantages), self.batch_size):
                batch = [c[start : start + self.batch_size] for c in columns]
                losses, stop = self._minibatch(net, adam, batch, clip_range, clip_range_vf)
                logged.append(losses)
                epoch_kl.append(losses.approx_kl)
                if stop:
                    break
            self._n_updates += 1
            if stop:
                break
        self._record(logged, epoch_kl, clip_range, clip_range_vf)

    def _minibatch(
        self,
        net: Network,
        adam: FlatAdam,
        batch: list[np.ndarray],
        clip_range: float,
        clip_range_vf: float | None,
    ) -> tuple[Losses, bool]:
        """Losses of one minibatch and, unless the KL stops the epoch, one optimizer step."""
        obs, actions, old_values, old_log_prob, advantages, returns = batch
        n = len(advantages)
        out = net.forward(obs)
        h_trunk, h_pi, h_vf, mean, values = out.trunk, out.pi, out.vf, out.mean, out.values
        log_std = net.log_std.detach().numpy()
        z = (actions - mean) / np.exp(log_std)  # (a - mu) / sigma
        log_prob = np.sum(-0.5 * z * z - log_std - np.float32(_LOG_SQRT_2PI), axis=1)
        if self.normalize_advantage and n > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std(ddof=1) + 1e-8)
        log_ratio = log_prob - old_log_prob
        ratio = np.exp(log_ratio)
        surrogate = ratio * advantages
        clipped = np.clip(ratio, 1 - clip_range, 1 + clip_range) * advantages
        if clip_range_vf is None:
            values_pred, passes = values, True
        else:
            delta = values - old_values
            values_pred = old_values + np.clip(delta, -clip_range_vf, clip_range_vf)
            passes = np.abs(delta) <= clip_range_vf
        policy_loss = -float(np.mean(np.minimum(surrogate, clipped)))
        value_loss = float(np.mean((returns - values_pred) ** 2))
        entropy_loss = -float(np.sum(_ENTROPY_CONSTANT + log_std.astype(np.float64)))
        approx_kl = np.mean((ratio - 1) - log_ratio)
        losses = Losses(
            policy=policy_loss,
            value=value_loss,
            entropy=entropy_loss,
            clip_fraction=float(np.mean(np.abs(ratio - 1) > clip_range)),
            approx_kl=approx_kl,
            loss=policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss,
        )
        if self.target_kl is not None and approx_kl > 1.5 * self.target_kl:
            return losses, True
        d_log_prob = np.where(surrogate <= clipped, surrogate, 0) * np.float32(-1 / n)
        d_mean = d_log_prob[:, None] * z * np.exp(-log_std)
        np.sum(d_log_prob[:, None] * (z * z - 1), axis=0, out=adam.grad(net.log_std))
        adam.grad(net.log_std)[...] -= np.float32(self.ent_coef)
        d_values = (values_pred - returns) * np.float32(2 * self.vf_coef / n) * passes
        d_pi = self._head_backward(net.action_net, h_pi[-1], d_mean, adam)
        d_vf = self._head_backward(net.value_net, h_vf[-1], d_values[:, None], adam)
        trunk_input_grad = bool(net.trunk.layers)
        d_trunk = [
            chain.backward(hs, d, adam, trunk_input_grad)
            for chain, hs, d in ((net.pi, h_pi, d_pi), (net.vf, h_vf, d_vf))
        ]
        if d_trunk[0] is not None and d_trunk[1] is not None:  # the trunk has layers
            net.trunk.backward(h_trunk, d_trunk[0] + d_trunk[1], adam, input_grad=False)
        adam.apply(self.max_grad_norm)
        return losses, False

    @staticmethod
    def _head_backward(
        head: nn.Linear, h: np.ndarray, d_out: np.ndarray, adam: FlatAdam
    ) -> np.ndarray:
        """Gradients of a Linear head into ``adam``'s buffer; returns ``dL/dh``."""
        _mm(d_out.T, h, out=adam.grad(head.weight))
        np.sum(d_out, axis=0, out=adam.grad(head.bias))
        return _mm(d_out, head.weight.detach().numpy())

    def _record(
        self,
        logged: list[Losses],
        epoch_kl: list[np.float32],
        clip_range: float,
        clip_range_vf: float | None,
    ) -> None:
        """SB3's ``train/*`` entries: means over all minibatches, KL over the last epoch."""
        buf = self.rollout_buffer
        record = self.logger.record
        record("train/entropy_loss", np.mean([x.entropy for x in logged]))
        record("train/policy_gradient_loss", np.mean([x.policy for x in logged]))
        record("train/value_loss", np.mean([x.value for x in logged]))
        record("train/approx_kl", np.mean(epoch_kl))
        record("train/clip_fraction", np.mean([x.clip_fraction for x in logged]))
        record("train/loss", logged[-1].loss)
        record(
            "train/explained_variance",
            explained_variance(buf.values.flatten(), buf.returns.flatten()),
        )
        record("train/std", torch.exp(self.policy.log_std).mean().item())
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)
