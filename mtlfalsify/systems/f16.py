"""The ARCH-COMP F16 ground collision avoidance benchmark, as a batched numba kernel.

The model is AeroBenchVV's (Heidlauf, Collins, Bolender and Bak, "Verification Challenges in
F-16 Ground Collision Avoidance and Other Automated Maneuvers", ARCH 2018) in the form the
ARCH-COMP falsification track runs it (requirement F16, ``G[0, 15] (altitude > 0)``): the MATLAB
script ``RunF16Sim`` with the ``'stevens'`` plant, the ``simpleGCAS`` autopilot and the default
settings, as FReaK's ARCH-COMP harness calls it (``Abdu-Hekal/FReaK``,
``benchmarks/blackBox/f16/orig_run_f16.m``). The plant is the Stevens & Lewis F-16
(:mod:`mtlfalsify.systems.f16_aero`, 13 states); an LQR inner loop adds three integrators (16
states). The search is over the initial attitude only: roll ``phi``, pitch ``theta`` and yaw
``psi`` (``x0`` names ``roll``, ``pitch``, ``yaw``, rad); there are no input signals. The other
initial states are fixed: airspeed ``airspeed`` (540 ft/s), angle of attack 2.1215 deg, sideslip,
rates and position 0, altitude ``altitude`` (4040 ft) and engine power 9 %.

Inner loop (AeroBenchVV's LQR gains, designed at the trim ``vt = 502`` ft/s,
``alpha = theta = 0.0389`` rad, 1000 ft, throttle 0.1395, elevator -0.7496 deg)::

    el = -0.7496 - K_long [alpha - 0.0389, q, e_Nz]
    [ail, rdr] = -K_lat [beta, p, r, e_ps, e_Ny]
    throttle = 0.1395 + throttle_ref
    throttle in [0, 1], el in [-25, 25], ail in [-21.5, 21.5], rdr in [-30, 30] deg
    e_Nz' = Nz - Nz_ref,  e_ps' = ps - ps_ref,  e_Ny' = Ny + r - Ny_r_ref
    ps = p cos(alpha - 0.0389) + r sin(alpha - 0.0389)

(``ps``, the stability-axis roll rate, takes the angle of attack's deviation from trim, as
AeroBenchVV computes it.) Outer loop: the speed hold ``throttle_ref = -0.25 (vt - 502)`` (on by
default in AeroBenchVV) and the GCAS, a mode per tick of ``TICK = 0.005`` s::

    wait  (t < 2 s):   Nz_ref = ps_ref = 0
    roll:  ps_ref = -4 e_phi - 1.2 p,  until |e_phi| < 5 deg and |p| < 1 deg/s
    pull:  Nz_ref = 5,                 until theta - alpha > 0 (the nose above the horizon)
    level: ps_ref = -e_phi - 0.3 p,  Nz_ref = -2 e_path - 0.3 p
    e_phi = phi - pi round(phi / pi),  e_path = (theta - alpha) - pi round((theta - alpha) / pi)

(``round`` as MATLAB's; the level hold damps the path angle with the roll rate ``p``, as the
source does). AeroBenchVV latches the mode in persistent variables from inside ode45's
derivative calls, i.e. at ode45's stage points; here the transitions are checked once a tick,
in the order above within one tick, and the references are recomputed from the state at every
derivative evaluation. The tick is a modelling choice: halving it from 0.01 s to 0.005 s moves
the lowest altitude by up to 3.2 ft, halving it again by less than 1e-4 ft.

Integration: classical RK4 in equal steps of at most ``max_step`` between consecutive ticks
and output samples (the mode is held over a step). The kernel is compiled with numba when it
is installed and runs as plain Python otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.space import SearchSpace
from mtlfalsify.machine import njit, prange  # numba's, or plain Python without it
from mtlfalsify.systems.f16_aero import plant_derivative
from mtlfalsify.trace import Trace

FloatArray = NDArray[np.float64]
HORIZON = 15.0
OUTPUT_DT = 0.01  # s, the default search space's sampling (as the ARCH harness)
TICK = 0.005  # s, the autopilot's sample time (module docstring)
N_STATES = 16  # 13 plant states and 3 integrators
ALPHA0 = math.radians(2.1215)
POWER0 = 9.0
WAIT, ROLL, PULL, LEVEL = 0.0, 1.0, 2.0, 3.0

ALPHA_TRIM = 0.0389
THROTTLE_TRIM, ELEVATOR_TRIM = 0.1395, -0.7496
AIRSPEED_TRIM = 502.0  # ft/s
K_LONG = np.array([-156.8801506723475, -31.037008068526642, -38.72983346216317])
K_LAT = np.array(
    [
        [37.84483, -25.40956, -6.82876, -332.88343, -17.15997],
        [-23.91233, 5.69968, -21.63431, 64.49490, -88.36203],
    ]
)
MANEUVER_START = 2.0  # s
EPS_PHI = math.radians(5.0)
EPS_P = math.radians(1.0)
K_ROLL, K_ROLL_RATE = 4.0, 1.2
NZ_PULL = 5.0
K_HOLD, K_PATH, K_HOLD_RATE = 1.0, 2.0, 0.3
K_SPEED = 0.25  # per ft/s
SIGNALS = ("altitude", "vt", "alpha", "roll", "pitch", "yaw", "mode", "Nz")


class F16:
    """Batched simulator of the ARCH-COMP F16 ground collision avoidance (module docstring).

    Args:
        altitude: Initial altitude in ft (ARCH-COMP: 4040).
        airspeed: Initial airspeed in ft/s (ARCH-COMP: 540).
        max_step: Largest RK4 step in seconds (each tick is cut into equal steps no longer
            than this; the default is one step a tick).

    Signals of the trace: ``altitude`` (ft), ``vt`` (ft/s), ``alpha``, ``roll``, ``pitch``,
    ``yaw`` (rad), ``mode`` (0 wait, 1 roll, 2 pull, 3 level) and ``Nz`` (g at the pilot, 0 in
    level flight).
    """

    initial: ClassVar[tuple[str, ...]] = ("roll", "pitch", "yaw")
    bounds: ClassVar[dict[str, tuple[float, float]]] = {
        "roll": (math.pi / 4 - math.pi / 20, math.pi / 4 + math.pi / 30),
        "pitch": (-2 * math.pi / 5, -2 * math.pi / 5 + math.pi / 20),
        "yaw": (-math.pi / 4 - math.pi / 8, -math.pi / 4 + math.pi / 8),
    }

    def __init__(
        self, altitude: float = 4040.0, airspeed: float = 540.0, max_step: float = TICK
    ) -> None:
        self.altitude = altitude
        self.airspeed = airspeed
        self.max_step = max_step

    def default_search_space(self, dt: float = OUTPUT_DT) -> SearchSpace:
        """The ARCH-COMP initial-attitude box over T = 15 s, sampled every ``dt``.

        Roll in [pi/4 - pi/20, pi/4 + pi/30] = [0.2 pi, 0.2833 pi], pitch in
        [-2 pi/5, -2 pi/5 + pi/20] = [-0.4 pi, -0.35 pi], yaw in [-pi/4 - pi/8, -pi/4 + pi/8]
        = [-0.375 pi, -0.125 pi] (the benchmark's README in ``MoonLightSuite/
        arch-comp-benchmarks``, ``models/F16``).
        """
        return SearchSpace(initial=dict(self.bounds), horizon=HORIZON, dt=dt)

    def initial_states(self, x0: Mapping[str, FloatArray]) -> FloatArray:
        """The ``(B, 16)`` initial states for the attitudes ``x0`` (module docstring).

        Raises:
            ConfigError: On missing or unknown names, mismatched shapes, non-finite values,
                a pitch of +-90 deg or more (the Euler angles' singularity), or an airspeed or
                altitude outside the model's range.
        """
        unknown = sorted(set(x0) - set(self.initial))
        missing = [n for n in self.initial if n not in x0]
        if unknown or missing:
            raise ConfigError(
                f"the F16 takes the initial states {list(self.initial)}; "
                f"missing {missing}, unknown {unknown}"
            )
        roll, pitch, yaw = (
            np.atleast_1d(np.asarray(x0[n], dtype=np.float64)) for n in self.initial
        )
        if not (roll.ndim == 1 and roll.shape == pitch.shape == yaw.shape):
            raise ConfigError(
                f"roll, pitch and yaw must have one shape (B,); got {roll.shape}, "
                f"{pitch.shape}, {yaw.shape}"
            )
        if not all(np.isfinite(a).all() for a in (roll, pitch, yaw)):
            raise ConfigError("initial roll, pitch and yaw must be finite")
        if np.any(np.abs(pitch) >= math.pi / 2):
            raise ConfigError("the initial pitch must lie strictly within (-pi/2, pi/2)")
        if not 300.0 <= self.airspeed <= 900.0:  # AeroBenchVV's limits of the model
            raise ConfigError(f"the airspeed must lie in [300, 900] ft/s, got {self.airspeed!r}")
        if not 0.0 <= self.altitude <= 50000.0:  # the thrust tables' range
            raise ConfigError(f"the altitude must lie in [0, 50000] ft, got {self.altitude!r}")
        states = np.zeros((roll.size, N_STATES))
        states[:, 0] = self.airspeed
        states[:, 1] = ALPHA0
        states[:, 3] = roll
        states[:, 4] = pitch
        states[:, 5] = yaw
        states[:, 11] = self.altitude
        states[:, 12] = POWER0
        return states

    def simulate(
        self,
        x0: Mapping[str, FloatArray],
        inputs: Mapping[str, FloatArray],
        times: FloatArray,
    ) -> Trace:
        """Simulate B runs from the initial attitudes ``x0`` (``roll``, ``pitch``, ``yaw``).

        Times must start at 0 and increase strictly; there are no inputs.

        Raises:
            ConfigError: On inputs, bad initial states or times, a bad step, or a run whose
                states stop being finite.
        """
        if inputs:
            raise ConfigError(f"the F16 has no input signals; got {sorted(inputs)}")
        states = self.initial_states(x0)
        times = np.ascontiguousarray(times, dtype=np.float64)
        if times.ndim != 1 or times.size < 1 or times[0] != 0.0 or np.any(np.diff(times) <= 0):
            raise ConfigError("times must be a 1-D array that starts at 0 and increases strictly")
        if not (np.isfinite(self.max_step) and self.max_step > 0):
            raise ConfigError(f"max_step must be positive, got {self.max_step!r}")
        out = np.empty((len(SIGNALS), states.shape[0], times.size))
        # a diverging run goes non-finite (numba silently; plain Python under MTLFALSIFY_NUMBA=off
        # would warn first): the check below reports it
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            _integrate(times, states, float(self.max_step), out)
        bad = np.flatnonzero(~np.isfinite(out).all(axis=(0, 2)))
        if bad.size:
            raise ConfigError(f"the F16 simulation of run {bad[0]} diverged (non-finite states)")
        return Trace(times, dict(zip(SIGNALS, out, strict=True)))


@njit(cache=True)
def matlab_round(x):
    """MATLAB's ``round``: to the nearest integer, halves away from zero (NaN, inf as they are).

    A diverging run's NaN must stay a NaN in both builds: plain Python's ``math.floor`` raises
    on it, numba's returns an arbitrary integer.
    """
    if not math.isfinite(x):
        return x
    return math.copysign(math.floor(abs(x) + 0.5), x)


@njit(cache=True)
def _roll_error(phi):
    """The roll angle from the nearest wings-level attitude: ``phi - pi round(phi / pi)``."""
    return phi - math.pi * matlab_round(phi / math.pi)


@njit(cache=True)
def references(mode, x):
    """``(Nz_ref, ps_ref, Ny_r_ref, throttle_ref)`` of the autopilot in ``mode`` at ``x``."""
    throttle = -K_SPEED * (x[0] - AIRSPEED_TRIM)
    if mode == ROLL:
        return 0.0, -K_ROLL * _roll_error(x[3]) - K_ROLL_RATE * x[6], 0.0, throttle
    if mode == PULL:
        return NZ_PULL, 0.0, 0.0, throttle
    if mode == LEVEL:
        path = x[4] - x[1]
        nz = -K_PATH * (path - math.pi * matlab_round(path / math.pi)) - K_HOLD_RATE * x[6]
        ps = -K_HOLD * _roll_error(x[3]) - K_HOLD_RATE * x[6]
        return nz, ps, 0.0, throttle
    return 0.0, 0.0, 0.0, throttle


@njit(cache=True)
def next_mode(mode, x, t):
    """The autopilot's mode after its tick at time ``t`` (module docstring)."""
    if mode == WAIT and t >= MANEUVER_START - 1e-9:
        mode = ROLL
    if mode == ROLL and abs(_roll_error(x[3])) < EPS_PHI and abs(x[6]) < EPS_P:
        mode = PULL
    if mode == PULL:
        theta, alpha = x[4], x[1]
        turns = matlab_round((theta - alpha if theta > 0.0 else theta + alpha) / (2.0 * math.pi))
        if theta - alpha - 2.0 * math.pi * turns > 0.0:
            mode = LEVEL
    return mode


@njit(cache=True)
def controls(x, mode, u):
    """Write the saturated LQR surface commands for ``mode`` at ``x`` into ``u``; return refs."""
    nz_ref, ps_ref, nyr_ref, throttle_ref = references(mode, x)
    dalpha = x[1] - ALPHA_TRIM
    el = ELEVATOR_TRIM - (K_LONG[0] * dalpha + K_LONG[1] * x[7] + K_LONG[2] * x[13])
    lateral = (x[2], x[6], x[8], x[14], x[15])
    ail = 0.0
    rdr = 0.0
    for j in range(5):
        ail -= K_LAT[0, j] * lateral[j]
        rdr -= K_LAT[1, j] * lateral[j]
    u[0] = min(max(THROTTLE_TRIM + throttle_ref, 0.0), 1.0)
    u[1] = min(max(el, -25.0), 25.0)
    u[2] = min(max(ail, -21.5), 21.5)
    u[3] = min(max(rdr, -30.0), 30.0)
    return nz_ref, ps_ref, nyr_ref


@njit(cache=True)
def closed_loop_derivative(x, mode, xd, u):
    """Write ``x'`` of the 16 states into ``xd`` (``u`` is scratch for the controls); return Nz."""
    nz_ref, ps_ref, nyr_ref = controls(x, mode, u)
    nz, ny = plant_derivative(x, u, xd)
    dalpha = x[1] - ALPHA_TRIM
    xd[13] = nz - nz_ref
    xd[14] = x[6] * math.cos(dalpha) + x[8] * math.sin(dalpha) - ps_ref
    xd[15] = ny + x[8] - nyr_ref
    return nz


@njit(cache=True)
def rk4_step(x, mode, h, work, u):
    """Advance ``x`` in place by one classical Runge-Kutta step of ``h``, the mode held.

    ``x <- x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k1 = f(x)``, ``k2 = f(x + h/2 k1)``,
    ``k3 = f(x + h/2 k2)``, ``k4 = f(x + h k3)``; ``work`` (5, 16) holds the stages.
    """
    k1, k2, k3, k4, y = work[0], work[1], work[2], work[3], work[4]
    closed_loop_derivative(x, mode, k1, u)
    for i in range(N_STATES):
        y[i] = x[i] + 0.5 * h * k1[i]
    closed_loop_derivative(y, mode, k2, u)
    for i in range(N_STATES):
        y[i] = x[i] + 0.5 * h * k2[i]
    closed_loop_derivative(y, mode, k3, u)
    for i in range(N_STATES):
        y[i] = x[i] + h * k3[i]
    closed_loop_derivative(y, mode, k4, u)
    for i in range(N_STATES):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def _record(x, mode, b, k, out, work, u):
    out[0, b, k] = x[11]
    out[1, b, k] = x[0]
    out[2, b, k] = x[1]
    out[3, b, k] = x[3]
    out[4, b, k] = x[4]
    out[5, b, k] = x[5]
    out[6, b, k] = mode
    out[7, b, k] = closed_loop_derivative(x, mode, work[0], u)


@njit(cache=True, parallel=True)
def _integrate(times, states, max_step, out):
    """Fill ``out[signal, run, sample]`` (the order of ``SIGNALS``) from ``states`` (B, 16)."""
    n_times = times.size
    for b in prange(states.shape[0]):  # runs are independent: one thread each
        x = states[b].copy()
        work = np.empty((5, N_STATES))
        u = np.empty(4)
        mode = next_mode(WAIT, x, 0.0)  # the tick at t = 0
        tick = 1
        k = 0
        t = 0.0
        _record(x, mode, b, 0, out, work, u)
        while k < n_times - 1:
            t_tick = tick * TICK
            t_next = min(times[k + 1], t_tick)
            span = t_next - t
            if span > 1e-12:
                n_steps = max(1, math.ceil(span / max_step - 1e-9))
                h = span / n_steps
                for _ in range(n_steps):
                    rk4_step(x, mode, h, work, u)
            t = t_next
            if abs(t - t_tick) <= 1e-9:
                mode = next_mode(mode, x, t)
                tick += 1
            if abs(t - times[k + 1]) <= 1e-9:
                k += 1
                _record(x, mode, b, k, out, work, u)
