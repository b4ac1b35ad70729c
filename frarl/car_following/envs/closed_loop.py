"""The closed loop "policy + environment" as an ``mtlfalsify`` System (the paper's black box).

In FRARL (paper, section "Falsification-Based RARL", Fig. 1) the trained agent and the
environment form the system Sigma that the falsifier attacks: x0 is the leader's initial
position and velocity, u its acceleration. :class:`ClosedLoopSystem` implements
:class:`mtlfalsify.falsify.system.System` over the batched simulator: all B candidates of a
population run in one rollout.

Inputs and outputs. ``times`` must be ``t0 + k dt`` (dt = 0.04 s) with at most
``max_steps + 1`` samples; input sample ``a_lead[:, k]`` is the leader's acceleration over
``[t_k, t_k+1)`` (the last one is unused: the trace ends at ``t_{T-1}``), clipped to the
leader's bounds. x0: ``v_lead0`` (clipped to >= 0), optional ``v_ego0`` (default v_lead0),
and the initial gap either as ``gap0`` (metres, raised to ``max(s_safe, 1 m)``: the start
rule) or as ``gap_offset`` (metres above that floor, the paper's [s_safe, s_safe + 40]
parameterisation, which wastes no search volume). The trace has the signals of
:data:`~frarl.car_following.envs.dynamics.SIGNAL_NAMES`, shape (B, T); after an episode ends
(collision, reverse, lane end) every signal holds its terminal value.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    CarFollowingBatch,
    CarFollowingParams,
    start_gap_floor,
)
from frarl.car_following.envs.rewards import check_system
from frarl.car_following.envs.rollout import Policy, RolloutResult, run_closed_loop
from mtlfalsify.errors import ConfigError
from mtlfalsify.trace import Trace

if TYPE_CHECKING:
    from mtlfalsify.falsify.space import SearchSpace

FloatArray = NDArray[np.float64]


class ClosedLoopSystem:
    """A policy driving the ego against a leader controlled by (x0, inputs).

    Args:
        system: ``"ba"`` or ``"acc"`` (selects the reward reported by :meth:`run`).
        policy: ``obs (B, 5) float32 -> actions (B, 1)`` in [-1, 1], or an SB3 model
            (``predict``), driven by its deterministic action as in :func:`frarl.evaluate`.
        params: World constants.
    """

    def __init__(
        self, system: str, policy: Policy, params: CarFollowingParams = DEFAULT_PARAMS
    ) -> None:
        self.system = check_system(system)
        if hasattr(policy, "predict"):  # an SB3 model: its deterministic action, as evaluate()
            from frarl.policy import deterministic_policy

            policy = deterministic_policy(policy)
        self.policy = policy
        self.params = params

    def simulate(
        self, x0: Mapping[str, FloatArray], inputs: Mapping[str, FloatArray], times: FloatArray
    ) -> Trace:
        """Simulate B closed loops; see the module docstring for the x0/inputs/times contract."""
        return self.run(x0, inputs, times).trace  # type: ignore[return-value]

    def run(
        self, x0: Mapping[str, FloatArray], inputs: Mapping[str, FloatArray], times: FloatArray
    ) -> RolloutResult:
        """Like :meth:`simulate`, but also return returns, outcomes and violation counts.

        Raises:
            ConfigError: On missing x0/inputs, bad shapes or times off the 25 Hz grid.
        """
        p = self.params
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size < 1 or t.size > p.max_steps + 1:
            raise ConfigError(f"times must be 1-D with 1..{p.max_steps + 1} samples, got {t.shape}")
        grid = t[0] + np.arange(t.size) * p.dt
        if not np.allclose(t, grid, rtol=0.0, atol=1e-6):
            raise ConfigError(f"times must be spaced by dt = {p.dt} s (the simulator's step)")
        if "a_lead" not in inputs:
            raise ConfigError(f"inputs must contain 'a_lead', got {sorted(inputs)}")
        a_lead = np.asarray(inputs["a_lead"], dtype=np.float64)
        if a_lead.ndim != 2 or a_lead.shape[1] != t.size:
            raise ConfigError(f"a_lead must have shape (B, {t.size}), got {a_lead.shape}")
        b = a_lead.shape[0]
        if "v_lead0" not in x0:
            raise ConfigError(f"x0 must contain 'v_lead0', got {sorted(x0)}")
        v_lead0 = np.maximum(_batch(x0, "v_lead0", b), 0.0)
        v_ego0 = _batch(x0, "v_ego0", b) if "v_ego0" in x0 else v_lead0
        if "gap_offset" in x0:
            gap0 = start_gap_floor(v_ego0, v_lead0, p) + np.maximum(_batch(x0, "gap_offset", b), 0)
        elif "gap0" in x0:
            gap0 = _batch(x0, "gap0", b)
        else:
            raise ConfigError("x0 must contain 'gap0' or 'gap_offset'")
        sim = CarFollowingBatch(b, p)
        # T samples need T - 1 steps; a one-column sequence still lets reset validate shapes.
        steps = t.size - 1
        used = sim.reset(gap0, v_lead0, v_ego0, a_lead[:, : max(steps, 1)])
        stats, signals = run_closed_loop(self.system, self.policy, sim, steps, record=True)
        trace = Trace(t, signals)  # type: ignore[arg-type]
        return RolloutResult(gap0=used, trace=trace, **stats)


def _batch(x0: Mapping[str, FloatArray], name: str, b: int) -> FloatArray:
    value = np.asarray(x0[name], dtype=np.float64).reshape(-1)
    if value.shape != (b,):
        raise ConfigError(f"x0['{name}'] must have shape ({b},), got {value.shape}")
    return value


def default_search_space(
    system: str | ClosedLoopSystem = "ba",
    *,
    control_points: int = 11,
    v_lead_range: tuple[float, float] = (10.0, 40.0),
    params: CarFollowingParams = DEFAULT_PARAMS,
) -> SearchSpace:
    """The falsification search space of the paper's setting for ``system``.

    x0: ``gap_offset`` in [0, gap_margin] m above the start floor (the paper's
    [s_safe, s_safe + 40]) and ``v_lead0`` in ``v_lead_range``; input: ``a_lead`` within the
    leader's physical bounds, ``control_points`` pchip knots over the 20 s horizon (every 2 s
    by default; pchip never overshoots, so the bounds hold), sampled at 25 Hz.

    Args:
        system: ``"ba"``, ``"acc"``, or a :class:`ClosedLoopSystem` (its system name).
        control_points: Knots of the leader's acceleration.
        v_lead_range: Range of the leader's initial velocity, m/s.
        params: World constants (gap margin, leader bounds, horizon); a
            :class:`ClosedLoopSystem` brings its own unless given.
    """
    from mtlfalsify.falsify.space import InputSignal, SearchSpace

    if isinstance(system, ClosedLoopSystem):
        params = system.params if params is DEFAULT_PARAMS else params
        system = system.system
    check_system(system)
    return SearchSpace(
        initial={"gap_offset": (0.0, params.gap_margin), "v_lead0": v_lead_range},
        inputs={"a_lead": InputSignal(params.lead_accel_bounds, control_points, "pchip")},
        horizon=params.max_steps * params.dt,
        dt=params.dt,
    )
