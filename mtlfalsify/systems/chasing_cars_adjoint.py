"""Chasing cars with gradients: reverse-mode sensitivities of the numba simulator.

:class:`DifferentiableChasingCars` adds ``simulate_torch`` to
:class:`~mtlfalsify.systems.chasing_cars.ChasingCars`. The forward pass is the same event-
located integration (:func:`_integrate_taped` runs the one integration loop
:func:`~mtlfalsify.systems.chasing_cars._run` that ``simulate`` runs, recording a tape), so
the trace equals ``simulate``'s bit for bit. The backward pass (:func:`_adjoint`) walks
the tape in reverse with the exact derivatives of every closed form: car 1's
``(phi1, phi2)`` step in the throttle and brake, each follower's mode ODE in its state and the
step length, and, where a guard fired inside a step, the crossing fraction
``theta = (threshold - gap_start) / (gap_end - gap_start)`` in both cars' positions.

Mode switches. Gradients are those of the recorded *mode sequence*: which guard fires at
which step is a discrete choice with no derivative, so a change of input that would make a
guard fire at another step is invisible to the gradient (the robustness jumps there). The
gradient falsifier's restarts, and the large steps of its line search, are what explore other
mode sequences; inside one sequence the gradient is exact (tested against finite differences).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch

from mtlfalsify.errors import ConfigError
from mtlfalsify.systems.chasing_cars import (
    BRAKING,
    CHASING,
    ChasingCars,
    _advance,
    _car1_phis,
    _inputs_at,
    _run,
    _steps_in,
    njit,
)
from mtlfalsify.torch import TensorTrace


class DifferentiableChasingCars(ChasingCars):
    """Chasing cars with ``simulate_torch`` (module docstring); ``simulate`` is unchanged."""

    def simulate_torch(
        self, x0: Mapping[str, torch.Tensor], inputs: Mapping[str, torch.Tensor], times: np.ndarray
    ) -> TensorTrace:
        """Simulate on tensors ``throttle``, ``brake`` (B, T); gradients by the adjoint.

        Raises:
            ConfigError: As :meth:`ChasingCars.simulate`.
        """
        if any(v.numel() for v in x0.values()):
            raise ConfigError(f"chasing cars has fixed initial states; got {sorted(x0)}")
        missing = [n for n in self.inputs if n not in inputs]
        if missing:
            raise ConfigError(
                f"chasing cars needs the inputs {list(self.inputs)}; missing {missing}"
            )
        times = np.ascontiguousarray(times, dtype=np.float64)
        throttle, brake = inputs["throttle"], inputs["brake"]
        if throttle.shape != brake.shape or throttle.shape[-1] != times.size:
            raise ConfigError(f"inputs must both have shape (B, {times.size})")
        out = _Simulate.apply(throttle, brake, times, float(self.max_step))
        signals = {f"y{i + 1}": out[i] for i in range(5)}
        signals.update({f"v{i + 1}": out[5 + i] for i in range(5)})
        signals.update(throttle=throttle, brake=brake)
        return TensorTrace(times, signals)


class _Simulate(torch.autograd.Function):
    """(throttle, brake) (B, T) -> states (10, B, T), backward by :func:`_adjoint`."""

    @staticmethod
    def forward(ctx, throttle, brake, times, max_step):
        th = np.ascontiguousarray(throttle.detach().cpu().numpy(), dtype=np.float64)
        br = np.ascontiguousarray(brake.detach().cpu().numpy(), dtype=np.float64)
        out = np.empty((10, th.shape[0], times.size))
        tapes = [_integrate_taped(times, th[b], br[b], max_step, out[:, b]) for b in range(len(th))]
        ctx.tapes, ctx.times, ctx.max_step, ctx.inputs = tapes, times, max_step, (th, br)
        ctx.device, ctx.dtype = throttle.device, throttle.dtype
        return torch.as_tensor(out, dtype=throttle.dtype, device=throttle.device)

    @staticmethod
    def backward(ctx, grad_out):
        g = np.ascontiguousarray(grad_out.detach().cpu().numpy(), dtype=np.float64)
        th, br = ctx.inputs
        g_th, g_br = np.zeros_like(th), np.zeros_like(br)
        for b, tape in enumerate(ctx.tapes):
            _adjoint(ctx.times, th[b], br[b], ctx.max_step, *tape, g[:, b], g_th[b], g_br[b])

        def tensor(a):
            return torch.as_tensor(a, dtype=ctx.dtype, device=ctx.device)

        return tensor(g_th), tensor(g_br), None, None


@njit(cache=True)
def _integrate_taped(times, throttle, brake, max_step, out):
    """One run of ``simulate`` (out (10, T)) through :func:`chasing_cars._run`, with its tape."""
    total = 0
    for k in range(times.size - 1):
        total += _steps_in(times[k + 1] - times[k], max_step)
    y_pre = np.empty((total, 5))
    v_pre = np.empty((total, 5))
    y_post = np.empty((total, 5))
    modes = np.empty((total, 5), dtype=np.int64)
    nexts = np.empty((total, 5), dtype=np.int64)
    thetas = np.full((total, 5), np.nan)  # NaN: no switch; theta, or 2 + theta if clamped
    thresholds = np.zeros((total, 5))
    _run(
        times,
        throttle,
        brake,
        max_step,
        out,
        True,
        y_pre,
        v_pre,
        y_post,
        modes,
        nexts,
        thetas,
        thresholds,
    )
    return y_pre, v_pre, y_post, modes, nexts, thetas, thresholds


@njit(cache=True)
def _advance_partials(mode, v, tau):
    """``(dy/dv, dy/dtau, dv/dv, dv/dtau)`` of :func:`chasing_cars._advance` (dy/dy = 1)."""
    if mode == CHASING:
        return -tau, -v - tau, 1.0, 1.0
    if mode == BRAKING:
        decay = math.exp(-tau)
        return -(1.0 - decay), -v * decay, decay, -v * decay
    return tau, v, 1.0, 0.0


@njit(cache=True)
def _adjoint(
    times,
    throttle,
    brake,
    max_step,
    y_pre,
    v_pre,
    y_post,
    modes,
    nexts,
    thetas,
    thresholds,
    g,
    g_th,
    g_br,
):
    """Accumulate d(sum g * out)/d(throttle, brake) into ``g_th``, ``g_br`` (reverse sweep)."""
    n_times = times.size
    ay = np.zeros(5)  # adjoints of the state after the current step
    av = np.zeros(5)
    pre_y = np.zeros(5)
    pre_v = np.zeros(5)
    step = y_pre.shape[0]
    for k in range(n_times - 2, -1, -1):
        for i in range(5):
            ay[i] += g[i, k + 1]
            av[i] += g[5 + i, k + 1]
        n_steps = _steps_in(times[k + 1] - times[k], max_step)
        h = (times[k + 1] - times[k]) / n_steps
        for s in range(n_steps - 1, -1, -1):
            step -= 1
            pre_y[:] = 0.0
            pre_v[:] = 0.0
            for i in range(4, 0, -1):
                m, m2, code = modes[step, i], nexts[step, i], thetas[step, i]
                y0, v0 = y_pre[step, i], v_pre[step, i]
                lead_start = y_pre[step, i - 1]
                by, bv = ay[i], av[i]
                if math.isnan(code):
                    dyv, _, dvv, _ = _advance_partials(m, v0, h)
                    pre_y[i] += by
                    pre_v[i] += by * dyv + bv * dvv
                    continue
                theta = code - 2.0 if code >= 2.0 else code
                _, v_mid = _advance(m, y0, v0, theta * h)
                dyv2, dyt2, dvv2, dvt2 = _advance_partials(m2, v_mid, (1.0 - theta) * h)
                b_ymid = by
                b_vmid = by * dyv2 + bv * dvv2
                b_tau2 = by * dyt2 + bv * dvt2
                dyv1, dyt1, dvv1, dvt1 = _advance_partials(m, v0, theta * h)
                b_y = b_ymid
                b_v = b_ymid * dyv1 + b_vmid * dvv1
                b_tau1 = b_ymid * dyt1 + b_vmid * dvt1
                if code < 2.0:  # theta not clamped: it moves with both cars' positions
                    b_theta = (b_tau1 - b_tau2) * h
                    y_a, _ = _advance(m, y0, v0, h)
                    gap_start = y0 - lead_start
                    gap_end = y_a - y_post[step, i - 1]
                    threshold = thresholds[step, i]
                    d = gap_end - gap_start
                    b_gs = b_theta * ((threshold - gap_start) - d) / (d * d)
                    b_ge = -b_theta * (threshold - gap_start) / (d * d)
                    b_y += b_gs
                    pre_y[i - 1] -= b_gs
                    ay[i - 1] -= b_ge  # lead_end is the leader's state after this step
                    dyva, _, _, _ = _advance_partials(m, v0, h)
                    b_y += b_ge
                    b_v += b_ge * dyva
                pre_y[i] += b_y
                pre_v[i] += b_v
            # car 1
            u, b, w = _inputs_at(throttle, brake, k, s, n_steps)
            v1 = v_pre[step, 0]
            bh = b * h
            phi1, phi2 = _car1_phis(b, h)
            if bh < 1e-4:  # the series branch of _car1_phis, differentiated
                dphi1 = -h * h / 2.0
                dphi2 = -h * h * h / 6.0
            else:
                dphi1 = (h * math.exp(-bh) - phi1) / b
                dphi2 = (-dphi1 - phi2) / b
            decay = math.exp(-bh)
            by, bv = ay[0], av[0]
            pre_y[0] += by
            pre_v[0] += by * phi1 + bv * decay
            b_u = -by * phi2 - bv * phi1
            b_b = by * (v1 * dphi1 - u * dphi2) + bv * (-v1 * h * decay - u * dphi1)
            g_th[k] += b_u * (1.0 - w)
            g_th[k + 1] += b_u * w
            g_br[k] += b_b * (1.0 - w)
            g_br[k + 1] += b_b * w
            for i in range(5):
                ay[i] = pre_y[i]
                av[i] = pre_v[i]
