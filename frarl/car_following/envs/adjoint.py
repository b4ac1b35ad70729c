"""The car-following closed loop with a hand-written reverse sweep (numba): fast gradients.

:func:`simulate` steps B closed loops "SB3 mean-action MLP + the dynamics of
:mod:`frarl.car_following.envs.dynamics`" in one numba kernel and :func:`adjoint` runs the exact
reverse-mode sweep of the same steps: from the gradient of any scalar with respect to every recorded
signal at every sample (``(8, B, T)``, e.g. what :class:`mtlfalsify.torch.TorchMonitor` gives back
for the robustness of eq. (9)) to the gradient with respect to the leader's command sequence and
the initial state. :class:`ClosedLoopFunction` wraps the pair as a ``torch.autograd.Function``,
so the differentiable decoding of the search space (pchip knots, ``mtlfalsify.torch.space``)
and the torch monitor stay what they are; only the 500-step closed loop leaves torch (where a
step cost ~30 tiny torch operations forward and backward, ~5 s per simulation; here about
2 ms per candidate and direction).

The equations are those of :class:`~frarl.car_following.envs.dynamics.CarFollowingBatch`, operation
for operation in float64: ``advance`` with the leader's (and, with ``standstill="hold"``, the
ego's) stop at ``s + v^2 / (2 |a|)``, the held ego's effective acceleration, the clips of
action and accelerations, the frozen terminal sample after a collision, reverse or lane end.
The policy is the actor's layer stack read from the SB3 model (:func:`read_mlp`): float32
observations as ``observe`` makes them, each linear layer accumulated in float64 and rounded to
float32 (torch's float32 GEMM rounds its 64-term sums in another order, so an action may
differ from the torch policy's in its last float32 bits: the traces agree with the numpy
rollout to float tolerance, tested, not bit for bit).

Derivatives. The same choices as the torch version (:mod:`frarl.car_following.envs.differentiable`),
so the two give equal gradients: clamps pass the gradient where the value lies in the closed bounds;
``action_to_accel``'s kink at u = 0 takes the ``u >= 0`` branch; a stop inside a step
differentiates ``s + v^2 / (-2 a)``; discrete events (which step a vehicle stops or the pair
ends) are constants of the sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from frarl.car_following.envs.dynamics import (
    OBSERVATION_BOUND,
    OBSERVATION_SCALE,
    CarFollowingParams,
)

#: Activation codes of :class:`Mlp` layers.
IDENTITY, TANH, RELU = 0, 1, 2
#: Rows of :func:`simulate`'s output, in the order of ``SIGNAL_NAMES``.
GAP, V_EGO, V_LEAD, A_EGO, A_LEAD, S_SAFE, S_EGO, S_LEAD = range(8)


@dataclass(frozen=True)
class Mlp:
    """An actor's layer stack, padded to one width: ``h_l = act_l(W_l h_{l-1} + b_l)``.

    Attributes:
        weights: ``(L, W, W)`` float64 (float32 values), layer l's ``W_l`` transposed
            (``weights[l, j, i] = W_l[i, j]``), zero beyond the layer's widths.
        biases: ``(L, W)`` float64 (float32 values).
        widths: ``(L + 1,)`` int64: the input width (5), each layer's width, 1 output.
        activations: ``(L,)`` int64 codes (:data:`TANH`, :data:`RELU`, :data:`IDENTITY`).
        low: The action box's lower bound (the policy's clamp).
        high: Its upper bound.
    """

    weights: NDArray[np.float64]
    biases: NDArray[np.float64]
    widths: NDArray[np.int64]
    activations: NDArray[np.int64]
    low: float
    high: float


def read_mlp(features: Any, policy_net: Any, head: Any, low: Any, high: Any) -> Mlp | None:
    """The mean-action network of an SB3 actor-critic as an :class:`Mlp`, or None.

    The actor is ``head(policy_net(features(obs)))`` clamped to ``[low, high]``: SB3's
    ``pi_features_extractor``, ``mlp_extractor.policy_net`` and ``action_net``. Features are
    SB3's ``FlattenExtractor`` or a ``trunk`` of Linear / Tanh / ReLU modules
    (:class:`frarl.training.ppo.SharedMlp`). Anything else (another feature extractor,
    another activation, a multi-dimensional action) gives None: the caller then
    differentiates the torch modules instead.
    """
    from torch import nn

    modules: list[nn.Module] = []
    if isinstance(features, nn.Module) and type(features).__name__ == "FlattenExtractor":
        pass  # flattening a (B, 5) batch is the identity
    elif isinstance(getattr(features, "trunk", None), nn.Sequential):
        modules += list(features.trunk)
    else:
        return None
    if not isinstance(policy_net, nn.Sequential) or not isinstance(head, nn.Linear):
        return None
    modules += [*policy_net, head]
    low, high = np.asarray(low, dtype=np.float32).reshape(-1), np.asarray(high).reshape(-1)
    if low.size != 1 or head.out_features != 1:
        return None
    layers: list[tuple[np.ndarray, np.ndarray, int]] = []
    codes = {nn.Tanh: TANH, nn.ReLU: RELU}
    for module in modules:
        if isinstance(module, nn.Linear):
            weight = module.weight.detach().cpu().numpy()
            bias = module.bias.detach().cpu().numpy() if module.bias is not None else None
            if weight.dtype != np.float32:
                return None
            layers.append((weight, np.zeros(len(weight), np.float32) if bias is None else bias, 0))
        elif type(module) in codes and layers and layers[-1][2] == IDENTITY:
            layers[-1] = (*layers[-1][:2], codes[type(module)])
        else:
            return None
    widths = [layers[0][0].shape[1]] + [w.shape[0] for w, _, _ in layers]
    if widths[0] != len(OBSERVATION_SCALE):
        return None
    size = max(widths)
    weights = np.zeros((len(layers), size, size))
    biases = np.zeros((len(layers), size))
    for i, (w, b, _) in enumerate(layers):
        weights[i, : w.shape[1], : w.shape[0]] = w.T
        biases[i, : b.size] = b
    return Mlp(
        weights,
        biases,
        np.asarray(widths, dtype=np.int64),
        np.asarray([code for _, _, code in layers], dtype=np.int64),
        float(low[0]),
        float(np.float32(high[0])),
    )


def _constants(params: CarFollowingParams) -> NDArray[np.float64]:
    """The world constants the kernels read, as one array (numba takes no dataclasses)."""
    lo, hi = params.ego_accel_bounds
    return np.array(
        [
            params.dt,
            params.a_max,
            params.delta,
            lo,
            hi,
            params.lane_length,
            params.ego_start,
            1.0 if params.standstill == "hold" else 0.0,
        ]
    )


def simulate(
    mlp: Mlp,
    params: CarFollowingParams,
    s_lead0: NDArray[np.float64],
    v_lead0: NDArray[np.float64],
    v_ego0: NDArray[np.float64],
    commands: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """B closed loops from their initial state under the (clipped) leader commands ``(B, T)``.

    Returns:
        ``(out, ends)``: the signals ``(8, B, T)`` (rows as ``SIGNAL_NAMES``; every sample
        after a pair's end holds its terminal value, as the rollout's) and, per pair, the
        number of steps it took (``T - 1`` if it ran to the end).
    """
    b, t = commands.shape
    out = np.empty((8, b, t))
    ends = np.empty(b, dtype=np.int64)
    _forward(
        _constants(params),
        *_network(mlp),
        _f64(s_lead0),
        _f64(v_lead0),
        _f64(v_ego0),
        _f64(commands),
        out,
        ends,
    )
    return out, ends


def adjoint(
    mlp: Mlp,
    params: CarFollowingParams,
    out: NDArray[np.float64],
    ends: NDArray[np.int64],
    commands: NDArray[np.float64],
    grad: NDArray[np.float64],
) -> tuple[NDArray[np.float64], ...]:
    """The reverse sweep: ``d(sum grad * out)`` with respect to the inputs of :func:`simulate`.

    Args:
        mlp: The policy.
        params: World constants.
        out: :func:`simulate`'s signals (the tape: every state of the step is recorded).
        ends: Its step counts.
        commands: The commands simulated.
        grad: The gradient of the scalar with respect to ``out``, ``(8, B, T)``.

    Returns:
        ``(d s_lead0, d v_lead0, d v_ego0, d commands)``, shapes (B,), (B,), (B,), (B, T).
    """
    b, t = commands.shape
    g_state = np.zeros((3, b))
    g_commands = np.zeros((b, t))
    _backward(
        _constants(params),
        *_network(mlp),
        out,
        ends,
        _f64(commands),
        _f64(grad),
        g_state,
        g_commands,
    )
    return g_state[0], g_state[1], g_state[2], g_commands


def _network(mlp: Mlp) -> tuple[Any, ...]:
    return (
        mlp.weights,
        mlp.biases,
        mlp.widths,
        mlp.activations,
        mlp.low,
        mlp.high,
        OBSERVATION_SCALE.astype(np.float32),
        float(OBSERVATION_BOUND),
    )


def _f64(array: Any) -> NDArray[np.float64]:
    return np.ascontiguousarray(array, dtype=np.float64)


class ClosedLoopFunction(torch.autograd.Function):
    """``(s_lead0, v_lead0, v_ego0, commands) -> signals (8, B, T)``; backward: :func:`adjoint`."""

    @staticmethod
    def forward(ctx, s_lead0, v_lead0, v_ego0, commands, mlp, params):  # noqa: D102
        arrays = [x.detach().cpu().numpy() for x in (s_lead0, v_lead0, v_ego0, commands)]
        out, ends = simulate(mlp, params, *arrays)
        ctx.tape = (mlp, params, out, ends, arrays[3])
        ctx.device, ctx.dtype = commands.device, commands.dtype
        return torch.as_tensor(out, dtype=commands.dtype, device=commands.device)

    @staticmethod
    def backward(ctx, grad_out):  # noqa: D102
        grad = grad_out.detach().cpu().numpy()
        grads = adjoint(*ctx.tape, grad)
        tensors = [torch.as_tensor(g, dtype=ctx.dtype, device=ctx.device) for g in grads]
        return (*tensors, None, None)


# ------------------------------------------------------------------------------ kernels


@njit(cache=True)
def _policy(obs, weights, biases, widths, activations, low, high, hidden):
    """The actor's clamped float32 action; ``hidden[l]`` receives layer l's outputs."""
    for j in range(widths[0]):
        hidden[0, j] = obs[j]
    z = np.empty(weights.shape[1])
    for layer in range(activations.size):
        out = widths[layer + 1]
        z[:out] = biases[layer, :out]
        for j in range(widths[layer]):  # axpy form: contiguous, vectorised, summed in j order
            h = np.float64(hidden[layer, j])
            for i in range(out):
                z[i] += weights[layer, j, i] * h
        for i in range(out):
            value = np.float32(z[i])
            code = activations[layer]
            if code == 1:
                value = np.float32(math.tanh(value))
            elif code == 2:
                value = max(value, np.float32(0.0))
            hidden[layer + 1, i] = value
    action = hidden[activations.size, 0]
    return min(max(action, low), high)


@njit(cache=True)
def _observe(s_e, v_e, a_e, s_l, v_l, a_l, scale, bound, obs):
    """``CarFollowingBatch.observe`` into ``obs``; returns the mask of unclipped features."""
    obs[0] = np.float32(s_l - s_e)
    obs[1] = np.float32(v_e - v_l)
    obs[2] = np.float32(v_e)
    obs[3] = np.float32(a_l)
    obs[4] = np.float32(a_e)
    inside = 0
    for j in range(5):
        value = obs[j] / scale[j]
        if -bound <= value <= bound:
            inside |= 1 << j
        obs[j] = min(max(value, -bound), bound)
    return inside


@njit(cache=True)
def _ego_accel(action, lo, hi):
    """``action_to_accel`` of the float32 action, then the ego's clip."""
    u = min(max(np.float64(action), -1.0), 1.0)
    accel = u * hi if u >= 0.0 else -u * lo
    return min(max(accel, lo), hi)


@njit(cache=True)
def _advance(s, v, a, dt, stop):
    """``dynamics.advance`` of one vehicle; returns ``(s', v', stopped)``."""
    v1 = v + a * dt
    s1 = s + v * dt + 0.5 * a * dt * dt
    if stop and v1 < 0.0:
        return s + v * v / (-2.0 * a), 0.0, True
    return s1, v1, False


@njit(cache=True)
def _forward(
    c,
    weights,
    biases,
    widths,
    activations,
    low,
    high,
    scale,
    bound,
    s_lead0,
    v_lead0,
    v_ego0,
    commands,
    out,
    ends,
):
    """Fill ``out`` (8, B, T) and ``ends`` (B,) (see :func:`simulate`)."""
    dt, a_max, delta, lo, hi, lane, ego_start, hold = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    n, t = commands.shape
    hidden = np.zeros((activations.size + 1, weights.shape[1]), dtype=np.float32)
    obs = np.zeros(5, dtype=np.float32)
    for b in range(n):
        s_e, v_e, a_e = ego_start, v_ego0[b], 0.0
        s_l, v_l, a_l = s_lead0[b], v_lead0[b], 0.0
        end = t - 1
        for k in range(t):
            if k > 0 and k <= end:
                _observe(s_e, v_e, a_e, s_l, v_l, a_l, scale, bound, obs)
                action = _policy(obs, weights, biases, widths, activations, low, high, hidden)
                a_cmd = _ego_accel(action, lo, hi)
                s_e1, v_e1, _ = _advance(s_e, v_e, a_cmd, dt, hold > 0.0)
                s_l1, v_l1, _ = _advance(s_l, v_l, commands[b, k - 1], dt, True)
                a_e = (v_e1 - v_e) / dt if hold > 0.0 and v_e1 == 0.0 else a_cmd
                a_l = (v_l1 - v_l) / dt
                s_e, v_e, s_l, v_l = s_e1, v_e1, s_l1, v_l1
                if end == t - 1 and (s_l - s_e <= 0.0 or v_e < 0.0 or s_l >= lane):
                    end = k
            out[GAP, b, k] = s_l - s_e
            out[V_EGO, b, k] = v_e
            out[V_LEAD, b, k] = v_l
            out[A_EGO, b, k] = a_e
            out[A_LEAD, b, k] = a_l
            out[S_SAFE, b, k] = (v_e * v_e - v_l * v_l) / (2.0 * a_max) + v_e * delta
            out[S_EGO, b, k] = s_e
            out[S_LEAD, b, k] = s_l
        ends[b] = end


@njit(cache=True)
def _backward(
    c,
    weights,
    biases,
    widths,
    activations,
    low,
    high,
    scale,
    bound,
    out,
    ends,
    commands,
    grad,
    g_state,
    g_commands,
):
    """The reverse sweep of :func:`_forward` (see :func:`adjoint`)."""
    dt, a_max, delta, lo, hi = c[0], c[1], c[2], c[3], c[4]
    hold = c[7] > 0.0
    n, t = commands.shape
    layers = activations.size
    hidden = np.zeros((layers + 1, weights.shape[1]), dtype=np.float32)
    back = np.zeros((layers + 1, weights.shape[1]))
    obs = np.zeros(5, dtype=np.float32)
    for b in range(n):
        # adjoints of the state (s_e, v_e, a_e, s_l, v_l, a_l) at the current sample
        bs_e = bv_e = ba_e = bs_l = bv_l = ba_l = 0.0
        for k in range(t - 1, -1, -1):
            v_e, v_l = out[V_EGO, b, k], out[V_LEAD, b, k]
            bs_l += grad[GAP, b, k] + grad[S_LEAD, b, k]
            bs_e += grad[S_EGO, b, k] - grad[GAP, b, k]
            bv_e += grad[V_EGO, b, k] + grad[S_SAFE, b, k] * (v_e / a_max + delta)
            bv_l += grad[V_LEAD, b, k] - grad[S_SAFE, b, k] * v_l / a_max
            ba_e += grad[A_EGO, b, k]
            ba_l += grad[A_LEAD, b, k]
            if k == 0 or k > ends[b]:
                continue  # sample 0 has no step before it; a frozen step is the identity
            # recompute step k - 1 from its starting state (sample k - 1)
            j = k - 1
            s_e, v_e, a_e = out[S_EGO, b, j], out[V_EGO, b, j], out[A_EGO, b, j]
            s_l, v_l, a_l = out[S_LEAD, b, j], out[V_LEAD, b, j], out[A_LEAD, b, j]
            inside = _observe(s_e, v_e, a_e, s_l, v_l, a_l, scale, bound, obs)
            raw = _policy(obs, weights, biases, widths, activations, low, high, hidden)
            action = hidden[layers, 0]
            a_cmd = _ego_accel(raw, lo, hi)
            _, v_e1, ego_stop = _advance(s_e, v_e, a_cmd, dt, hold)
            _, _, lead_stop = _advance(s_l, v_l, commands[b, j], dt, True)
            # a_l' = (v_l' - v_l) / dt; a_e' = (v_e' - v_e) / dt where a held ego is at 0
            bv_l1 = bv_l + ba_l / dt
            nv_l = -ba_l / dt
            bv_e1 = bv_e
            nv_e = 0.0
            b_accel = 0.0
            if hold and v_e1 == 0.0:
                bv_e1 += ba_e / dt
                nv_e -= ba_e / dt
            else:
                b_accel += ba_e
            # the leader's advance
            a = commands[b, j]
            if lead_stop:
                ns_l = bs_l
                nv_l += -bs_l * v_l / a
                g_commands[b, j] += bs_l * v_l * v_l / (2.0 * a * a)
            else:
                ns_l = bs_l
                nv_l += bv_l1 + bs_l * dt
                g_commands[b, j] += bv_l1 * dt + bs_l * 0.5 * dt * dt
            # the ego's advance
            if ego_stop:
                ns_e = bs_e
                nv_e += -bs_e * v_e / a_cmd
                b_accel += bs_e * v_e * v_e / (2.0 * a_cmd * a_cmd)
            else:
                ns_e = bs_e
                nv_e += bv_e1 + bs_e * dt
                b_accel += bv_e1 * dt + bs_e * 0.5 * dt * dt
            # accel = clip(action_to_accel(clip(clamp(y, low, high), -1, 1)), lo, hi)
            u = min(max(np.float64(raw), -1.0), 1.0)
            accel = u * hi if u >= 0.0 else -u * lo
            b_y = 0.0
            if lo <= accel <= hi and -1.0 <= np.float64(raw) <= 1.0 and low <= action <= high:
                b_y = b_accel * (hi if u >= 0.0 else -lo)
            # the MLP, output to input
            for i in range(widths[layers]):
                back[layers, i] = 0.0
            back[layers, 0] = b_y
            for layer in range(layers - 1, -1, -1):
                code = activations[layer]
                for i in range(widths[layer + 1]):
                    h = np.float64(hidden[layer + 1, i])
                    if code == 1:
                        back[layer + 1, i] *= 1.0 - h * h
                    elif code == 2 and h <= 0.0:
                        back[layer + 1, i] = 0.0
                back[layer, : widths[layer]] = 0.0
                for i in range(widths[layer + 1]):
                    coefficient = back[layer + 1, i]
                    for m in range(widths[layer]):
                        back[layer, m] += weights[layer, m, i] * coefficient
            # observations: features / scale, clamped
            for m in range(5):
                if not inside & (1 << m):
                    back[0, m] = 0.0
                else:
                    back[0, m] /= scale[m]
            ns_l += back[0, 0]
            ns_e -= back[0, 0]
            nv_e += back[0, 1] + back[0, 2]
            nv_l -= back[0, 1]
            na_l = back[0, 3]
            na_e = back[0, 4]
            bs_e, bv_e, ba_e, bs_l, bv_l, ba_l = ns_e, nv_e, na_e, ns_l, nv_l, na_l
        g_state[0, b] = bs_l
        g_state[1, b] = bv_l
        g_state[2, b] = bv_e
