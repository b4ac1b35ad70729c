"""The car-following closed loop on torch tensors: a differentiable mtlfalsify System.

:class:`DifferentiableClosedLoop` is a
:class:`~frarl.car_following.envs.closed_loop.ClosedLoopSystem` (its numpy ``simulate`` is
unchanged) that also offers ``simulate_torch``: the same closed loop written with torch operations,
so the robustness of a trace can be differentiated with respect to the leader's initial state and
acceleration control points through the policy (a torch MLP) and the dynamics. The equations are
those of :mod:`frarl.car_following.envs.dynamics`, operation for operation (float64 state, float32
observations, the policy's float32 action), so the float64 trace equals the numpy simulator's
wherever the policy returns the same floats (it does for the same module on the same batch; BLAS may
round a matmul differently when the numpy rollout compacts its batch, a last-ulp difference).

Two ways to the gradient. For an SB3 actor-critic (:func:`sb3_actor`, :func:`closed_loop`)
``simulate_torch`` runs the numba closed loop of :mod:`frarl.car_following.envs.adjoint` and its
hand-written reverse sweep (one ``torch.autograd.Function``, milliseconds per candidate); for any
other differentiable actor, :meth:`DifferentiableClosedLoop.simulate_autograd` steps the closed loop
in torch operations and autograd differentiates it (seconds per candidate). Both make the
choices below, and are tested to give the same gradients.

Discrete events, and what the gradient sees:

* *Leader stop at v = 0.* A leader whose velocity would cross zero stops at
  ``s + v^2 / (2 |a|)``: a smooth function of ``(s, v, a)`` inside the step, so the gradient
  with respect to the braking that stops it is the true one; once stopped, further braking
  changes nothing and its gradient is zero, which is also true.
* *Collision / reverse / lane end.* The numpy loop freezes a pair at its terminal sample;
  here every pair is stepped and ``torch.where`` on the (value-determined) running mask keeps
  the frozen values, so the terminal sample -- where ``G (gap > 0 & v_ego >= 0)`` attains its
  minimum -- carries the gradient of everything that led to it, and nothing after it does.
* *Clipping* of actions and accelerations (``clamp``) has zero gradient when saturated.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch

from frarl.car_following.envs.adjoint import ClosedLoopFunction, read_mlp
from frarl.car_following.envs.closed_loop import ClosedLoopSystem
from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    OBSERVATION_BOUND,
    OBSERVATION_SCALE,
    SIGNAL_NAMES,
    CarFollowingParams,
)
from mtlfalsify.errors import ConfigError
from mtlfalsify.torch import TensorTrace

Tensor = torch.Tensor
#: ``obs (B, 5) float32 tensor -> actions (B, 1)`` in [-1, 1], differentiable.
Actor = Callable[[Tensor], Tensor]


def closed_loop(
    system: str, policy: Callable[[np.ndarray], Any], params: CarFollowingParams = DEFAULT_PARAMS
) -> ClosedLoopSystem:
    """The closed loop of a batched deterministic policy, differentiable where it can be.

    A policy made by :func:`frarl.policy.deterministic_policy` from an
    SB3 Gaussian actor-critic carries that actor-critic (``policy.actor_critic``): its closed
    loop is a :class:`DifferentiableClosedLoop` (``simulate`` still runs ``policy``, so the
    trace is the evaluation's; ``simulate_torch`` runs the adjoint of
    :mod:`frarl.car_following.envs.adjoint`). Any other policy gives a plain
    :class:`ClosedLoopSystem`. This is the one construction the training paths
    (``frarl.car_following.training.envs`` and the VecEnv that FRARL's callback falsifies) share, so
    ``falsification.method: gradient`` works in both.
    """
    actor_critic = getattr(policy, "actor_critic", None)
    if actor_critic is None:
        return ClosedLoopSystem(system, policy, params)
    return DifferentiableClosedLoop(system, sb3_actor(actor_critic), params, policy=policy)


def sb3_actor(model: Any) -> Actor:
    """The deterministic action of an SB3 Gaussian actor-critic as a differentiable function.

    The same computation as :func:`frarl.policy.deterministic_policy`:
    the mean ``action_net(mlp_extractor.forward_actor(features(obs)))`` clamped to the action box.
    ``model`` is the SB3 model or its ``policy`` (the actor-critic module).

    Raises:
        ConfigError: If ``model`` has no such policy.
    """
    policy = model if isinstance(model, torch.nn.Module) else getattr(model, "policy", None)
    needed = ("extract_features", "action_net", "mlp_extractor", "action_space")
    if policy is None or not all(hasattr(policy, name) for name in needed):
        raise ConfigError(f"{type(model).__name__} has no SB3 actor-critic policy to differentiate")
    low = torch.as_tensor(policy.action_space.low)
    high = torch.as_tensor(policy.action_space.high)
    # a frozen copy: gradients flow to the inputs only, never into the agent's .grad (the
    # system is rebuilt for every falsification round, so the copy is the current policy)
    return _MeanAction(policy, low, high).requires_grad_(False)


class _MeanAction(torch.nn.Module):
    """``clamp(action_net(mlp_extractor.forward_actor(features(obs))), low, high)``.

    Holds copies of the three actor modules only: the policy object itself may carry the
    last rollout's distribution (non-leaf tensors of the autograd graph), which
    ``copy.deepcopy`` refuses.
    """

    def __init__(self, policy: Any, low: Tensor, high: Tensor) -> None:
        super().__init__()
        self.features = copy.deepcopy(policy.pi_features_extractor)
        self.mlp_extractor = copy.deepcopy(policy.mlp_extractor)
        self.action_net = copy.deepcopy(policy.action_net)
        self.observation_space = policy.observation_space
        self.normalize_images = policy.normalize_images
        self.low, self.high = low, high

    def forward(self, obs: Tensor) -> Tensor:
        """The deterministic action of a batch of observations."""
        from stable_baselines3.common.preprocessing import preprocess_obs

        x = preprocess_obs(obs, self.observation_space, normalize_images=self.normalize_images)
        features = self.features(x)
        return torch.clamp(
            self.action_net(self.mlp_extractor.forward_actor(features)), self.low, self.high
        )


def numpy_policy(actor: Actor) -> Callable[[np.ndarray], np.ndarray]:
    """The actor as the numpy policy ``obs (B, 5) float32 -> (B, 1)`` of the rollouts."""

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy()

    return policy


class DifferentiableClosedLoop(ClosedLoopSystem):
    """The closed loop with a differentiable ``simulate_torch`` (module docstring).

    Args:
        system: ``"ba"`` or ``"acc"``.
        actor: ``obs (B, 5) float32 tensor -> actions (B, 1)``, e.g. :func:`sb3_actor`.
        params: World constants.
        policy: The numpy policy of :meth:`simulate` (default: :func:`numpy_policy` of
            ``actor``); pass the evaluation's own policy to keep ``simulate`` unchanged.
    """

    def __init__(
        self,
        system: str,
        actor: Actor,
        params: CarFollowingParams = DEFAULT_PARAMS,
        *,
        policy: Callable[[np.ndarray], Any] | None = None,
    ) -> None:
        super().__init__(system, numpy_policy(actor) if policy is None else policy, params)
        self.actor = actor
        #: The actor's layers for the adjoint (frarl.car_following.envs.adjoint); None: autograd.
        self.mlp = None
        if isinstance(actor, _MeanAction):
            net = actor.mlp_extractor.policy_net
            self.mlp = read_mlp(actor.features, net, actor.action_net, actor.low, actor.high)

    def simulate_torch(
        self, x0: Mapping[str, Tensor], inputs: Mapping[str, Tensor], times: np.ndarray
    ) -> TensorTrace:
        """Simulate B closed loops on tensors (x0/inputs/times as :meth:`simulate`).

        Raises:
            ConfigError: On missing x0/inputs, bad shapes or times off the simulator's grid.
        """
        p = self.params
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or t.size > p.max_steps + 1:
            raise ConfigError(f"times must be 1-D with 1..{p.max_steps + 1} samples, got {t.shape}")
        if not np.allclose(t, t[0] + np.arange(t.size) * p.dt, rtol=0.0, atol=1e-6):
            raise ConfigError(f"times must be spaced by dt = {p.dt} s (the simulator's step)")
        if "a_lead" not in inputs or "v_lead0" not in x0:
            raise ConfigError("x0 needs 'v_lead0' and inputs need 'a_lead'")
        commands = inputs["a_lead"]
        if commands.dim() != 2 or commands.shape[1] != t.size:
            raise ConfigError(f"a_lead must have shape (B, {t.size}), got {tuple(commands.shape)}")
        state = self._initial_state(x0, commands)
        lo_lead, hi_lead = p.lead_accel_bounds
        commands = torch.clamp(commands, lo_lead, hi_lead)
        if (
            self.mlp is not None
        ):  # the numba closed loop and its adjoint (car_following.envs.adjoint)
            out = ClosedLoopFunction.apply(
                state["s_lead"], state["v_lead"], state["v_ego"], commands, self.mlp, p
            )
            return TensorTrace(t, dict(zip(SIGNAL_NAMES, out, strict=True)))
        return self.simulate_autograd(state, commands, t)

    def simulate_autograd(
        self, state: dict[str, Tensor], commands: Tensor, t: np.ndarray
    ) -> TensorTrace:
        """The closed loop in torch operations from an initial state, differentiated by autograd.

        The path of actors :func:`~frarl.car_following.envs.adjoint.read_mlp` cannot read (any
        differentiable callable), and the reference the adjoint is tested against.
        """
        running = torch.ones(commands.shape[0], dtype=torch.bool, device=commands.device)
        samples = [self._signals(state)]
        for k in range(t.size - 1):
            new = self._step(state, commands[:, k])
            state = {name: torch.where(running, new[name], state[name]) for name in state}
            samples.append(self._signals(state))
            running = running & ~self._ended(state, k + 1, t.size - 1)
        signals = {name: torch.stack([s[name] for s in samples], dim=1) for name in SIGNAL_NAMES}
        return TensorTrace(t, signals)

    def _initial_state(self, x0: Mapping[str, Tensor], commands: Tensor) -> dict[str, Tensor]:
        """The reset of :meth:`CarFollowingBatch.reset` under the closed loop's x0 rules."""
        p = self.params
        v_lead0 = torch.clamp(x0["v_lead0"].to(commands.dtype), min=0.0)
        v_ego0 = x0.get("v_ego0", v_lead0)
        if bool((v_ego0 < 0).any()):
            raise ConfigError(
                "initial velocities must be >= 0 (the episode starts driving forward)"
            )
        floor = torch.clamp(_safe_distance(v_ego0, v_lead0, p), min=p.min_start_gap)
        if "gap_offset" in x0:
            gap = floor + torch.clamp(x0["gap_offset"], min=0.0)
        elif "gap0" in x0:
            gap = x0["gap0"]
        else:
            raise ConfigError("x0 must contain 'gap0' or 'gap_offset'")
        gap = torch.maximum(gap, floor)  # place_leader: never inside the safe distance
        zero = torch.zeros_like(v_lead0)
        return {
            "s_ego": torch.full_like(v_lead0, p.ego_start),
            "v_ego": v_ego0 + zero,
            "a_ego": zero,
            "s_lead": p.ego_start + gap,
            "v_lead": v_lead0,
            "a_lead": zero,
        }

    def _step(self, state: dict[str, Tensor], a_cmd: Tensor) -> dict[str, Tensor]:
        """:meth:`CarFollowingBatch.step` with the policy's action (all pairs)."""
        p = self.params
        action = self.actor(_observe(state)).to(torch.float64).reshape(-1)
        u = torch.clamp(action, -1.0, 1.0)
        lo, hi = p.ego_accel_bounds
        accel = torch.where(u >= 0.0, u * hi, -u * lo)  # action_to_accel
        a_ego = torch.clamp(accel, lo, hi)
        hold = p.standstill == "hold"
        s_ego, v_ego = _advance(state["s_ego"], state["v_ego"], a_ego, p.dt, stop_at_zero=hold)
        s_lead, v_lead = _advance(state["s_lead"], state["v_lead"], a_cmd, p.dt, stop_at_zero=True)
        if hold:
            a_ego = torch.where(v_ego == 0.0, (v_ego - state["v_ego"]) / p.dt, a_ego)
        a_lead = (v_lead - state["v_lead"]) / p.dt
        return {
            "s_ego": s_ego,
            "v_ego": v_ego,
            "a_ego": a_ego,
            "s_lead": s_lead,
            "v_lead": v_lead,
            "a_lead": a_lead,
        }

    def _ended(self, state: dict[str, Tensor], steps: int, horizon: int) -> Tensor:
        """:meth:`CarFollowingBatch.outcome` is not RUNNING (collision, reverse, lane end)."""
        gap = state["s_lead"] - state["s_ego"]
        over = (gap <= 0.0) | (state["v_ego"] < 0.0) | (state["s_lead"] >= self.params.lane_length)
        return over.detach() | (steps >= horizon)

    def _signals(self, state: dict[str, Tensor]) -> dict[str, Tensor]:
        """:meth:`CarFollowingBatch.signals` of a state."""
        return {
            "gap": state["s_lead"] - state["s_ego"],
            "v_ego": state["v_ego"],
            "v_lead": state["v_lead"],
            "a_ego": state["a_ego"],
            "a_lead": state["a_lead"],
            "s_safe": _safe_distance(state["v_ego"], state["v_lead"], self.params),
            "s_ego": state["s_ego"],
            "s_lead": state["s_lead"],
        }


def _safe_distance(v_follow: Tensor, v_lead: Tensor, p: CarFollowingParams) -> Tensor:
    """Eq. (12), as :func:`frarl.car_following.envs.dynamics.safe_distance`."""
    return (v_follow * v_follow - v_lead * v_lead) / (2.0 * p.a_max) + v_follow * p.delta


def _advance(
    s: Tensor, v: Tensor, a: Tensor, dt: float, *, stop_at_zero: bool
) -> tuple[Tensor, Tensor]:
    """:func:`frarl.car_following.envs.dynamics.advance` (a stopper's denominator kept finite)."""
    v1 = v + a * dt
    s1 = s + v * dt + 0.5 * a * dt * dt
    if stop_at_zero:
        stops = (v1 < 0.0).detach()
        denominator = torch.where(stops, -2.0 * a, torch.ones_like(a))
        s1 = torch.where(stops, s + v * v / denominator, s1)
        v1 = torch.where(stops, torch.zeros_like(v1), v1)
    return s1, v1


def _observe(state: dict[str, Tensor]) -> Tensor:
    """:meth:`CarFollowingBatch.observe`: float32 features / scale, clipped."""
    features = torch.stack(
        [
            state["s_lead"] - state["s_ego"],
            state["v_ego"] - state["v_lead"],
            state["v_ego"],
            state["a_lead"],
            state["a_ego"],
        ],
        dim=1,
    ).to(torch.float32)
    scale = torch.as_tensor(OBSERVATION_SCALE, device=features.device)
    return torch.clamp(features / scale, -OBSERVATION_BOUND, OBSERVATION_BOUND)
