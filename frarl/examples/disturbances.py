"""What the wind examples share: Dryden turbulence, ``1 - cos`` gusts, per-step inputs, free steps.

**Dryden turbulence** (MIL-F-8785C, low-altitude form, below 1,000 ft). At height ``h`` (ft)
the along-wind scale and intensity are::

    L_u = h / (0.177 + 0.000823 h)^1.2            sigma_u = 0.1 W20 / (0.177 + 0.000823 h)^0.4
    L_w = h                                        sigma_w = 0.1 W20

(``W20`` the wind speed at 20 ft). Each component is white noise through the first-order
filter ``sigma sqrt(2 L / (pi V)) / (1 + (L / V) s)``, ``V`` the speed at which the air moves
past the vehicle (Taylor's frozen turbulence). Sampled exactly every ``dt`` it is the AR(1)
``u_k = a u_{k-1} + sigma sqrt(1 - a^2) e_k``, ``a = exp(-V dt / L)``, started in its
stationary law ``N(0, sigma^2)``.

**Discrete gust** of the airworthiness gust criteria (EASA CS-25.341)::

    w(t) = (U / 2) (1 - cos(2 pi (t - t0) / T))        for t0 <= t <= t0 + T, else 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import InputSignal, SearchSpace

FEET = 0.3048  # m


def dryden_scale_and_intensity(height: float, w20: float) -> dict[str, float]:
    """Dryden's low-altitude scales (m) and intensities (m/s) at ``height`` m for ``w20`` m/s.

    Returns ``{"scale_u", "sigma_u", "scale_w", "sigma_w"}`` (module docstring; the formulas
    take feet, so ``height`` is converted and the scales converted back).
    """
    h_ft = height / FEET
    denominator = 0.177 + 0.000823 * h_ft
    return {
        "scale_u": FEET * h_ft / denominator**1.2,
        "sigma_u": 0.1 * w20 / denominator**0.4,
        "scale_w": height,
        "sigma_w": 0.1 * w20,
    }


def dryden_turbulence(
    rng: np.random.Generator, samples: int, *, sigma: float, scale: float, speed: float, dt: float
) -> np.ndarray:
    """``samples`` values of one Dryden component, the exact AR(1) sampling (module docstring)."""
    a = np.exp(-speed * dt / scale)
    noise = rng.standard_normal(samples) * sigma * np.sqrt(1.0 - a * a)
    turbulence = np.empty(samples)
    turbulence[0] = rng.standard_normal() * sigma  # the stationary distribution
    for k in range(1, samples):
        turbulence[k] = a * turbulence[k - 1] + noise[k]
    return turbulence


def one_minus_cos_gust(
    times: np.ndarray, amplitude: float, start: float, duration: float
) -> np.ndarray:
    """The CS-25.341 gust ``(U/2)(1 - cos(2 pi (t - t0) / T))`` on ``[t0, t0 + T]`` at ``times``."""
    t = np.asarray(times, dtype=np.float64) - start
    inside = (t >= 0.0) & (t <= duration)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(2 * np.pi * t / duration)), 0.0)


def per_step(signal: Any, samples: int) -> np.ndarray:
    """A scenario input as ``samples`` float values (shorter ones held at their last value).

    Raises:
        ConfigError: An empty signal.
    """
    values = np.asarray(signal, dtype=np.float64).reshape(-1)
    if values.size == 0:
        raise ConfigError("a scenario input signal needs at least one sample")
    return np.pad(values[:samples], (0, max(0, samples - values.size)), mode="edge").copy()


def free_switching_signal(signal: InputSignal, horizon: float, segments: int) -> InputSignal:
    """``signal``'s bounds as ``segments`` steps whose switch times are searched too.

    Every segment lasts at least a quarter of an equal one: ``min_dwell = horizon / (4
    segments)``. It contains every bang-bang input with ``segments - 1`` switches or fewer.
    """
    return InputSignal(signal.bounds, segments, "constant", min_dwell=horizon / (4 * segments))


def free_switching_steps(space: SearchSpace) -> SearchSpace:
    """``space``'s box with every input as free-switching steps of twice its control points.

    :func:`free_switching_signal` with ``2 k`` segments for an input of ``k`` control points
    (``min_dwell = horizon / (8 k)``). The initial ranges, bounds and sampling times are
    ``space``'s.
    """
    inputs = {
        name: free_switching_signal(signal, space.horizon, 2 * signal.control_points)
        for name, signal in space.inputs.items()
    }
    return SearchSpace(
        initial=dict(space.initial), inputs=inputs, horizon=space.horizon, times=space.times
    )
