"""The F-16's rigid-body equations with the Stevens & Lewis low-fidelity aerodynamic tables.

The plant of the ARCH-COMP F16 benchmark (``mtlfalsify.systems.f16``): the 13-state nonlinear
F-16 of Stevens & Lewis, "Aircraft Control and Simulation", 2nd ed. (2003), Appendix A (the
``subf16`` model and its table lookups), as AeroBenchVV (Heidlauf et al., "Verification
Challenges in F-16 Ground Collision Avoidance and Other Automated Maneuvers", ARCH 2018)
integrates it. State ``x``: airspeed ``vt`` (ft/s), angle of attack ``alpha``, sideslip
``beta``, roll ``phi``, pitch ``theta``, yaw ``psi`` (rad), body rates ``p, q, r`` (rad/s),
north and east position and altitude ``h`` (ft), engine power level ``pow`` (percent). Controls
``u``: throttle (0..1) and elevator, aileron, rudder deflections (deg).

Aerodynamics (``alpha``, ``beta`` in degrees; ``el, ail, rdr`` in degrees; every table is
interpolated linearly and extrapolated linearly from its end pieces, as the book's lookups do)::

    CX = CX(alpha, el) + cbar q / (2 vt) CXq(alpha)
    CY = -0.02 beta + 0.021 ail/20 + 0.086 rdr/30 + b / (2 vt) (CYr r + CYp p)
    CZ = CZ(alpha) (1 - (beta / 57.3)^2) - 0.19 el/25 + cbar q / (2 vt) CZq(alpha)
    Cl = sgn(beta) CL(alpha, |beta|) + DLDA ail/20 + DLDR rdr/30 + b / (2 vt) (Clr r + Clp p)
    Cm = CM(alpha, el) + cbar q / (2 vt) Cmq(alpha)
    Cn = sgn(beta) CN(alpha, |beta|) + DNDA ail/20 + DNDR rdr/30 + b / (2 vt) (Cnr r + Cnp p)

(the moment-transfer terms ``CZ (xcgr - xcg)`` and ``CY (xcgr - xcg) cbar / b`` vanish: the
centre of gravity is at the reference ``xcg = xcgr = 0.35``). Engine: commanded power
``tgear(throttle)`` (64.94 thtl below 0.77, 217.38 thtl - 117.38 above), a first-order lag with
the book's ``rtau`` time constants (``pdot``), thrust interpolated in the idle, military and
maximum tables over altitude and Mach. Air data: ``rho = 2.377e-3 (1 - 0.703e-5 h)^4.14``,
temperature ``519 (1 - 0.703e-5 h)`` R (390 R from 35 000 ft), Mach ``vt / sqrt(1.4 * 1716.3 T)``,
``qbar = rho vt^2 / 2``. Rigid body (flat Earth, body axes ``u = vt cos(alpha) cos(beta)``,
``v = vt sin(beta)``, ``w = vt sin(alpha) cos(beta)``; ``m^-1 = 1.57e-3`` 1/slug, the book's
inertia constants ``c1..c9`` from ``Ixx = 9496``, ``Iyy = 55814``, ``Izz = 63100``, ``Ixz = 982``
slug ft^2, e.g. ``c5 = (Izz - Ixx) / Iyy``, ``c7 = 1 / Iyy``, and the engine's angular momentum
``he = 160`` slug ft^2/s)::

    u' = r v - q w - g sin(theta) + (qbar S CX + T) / m
    v' = p w - r u + g cos(theta) sin(phi) + qbar S CY / m
    w' = q u - p v + g cos(theta) cos(phi) + qbar S CZ / m
    vt' = (u u' + v v' + w w') / vt,  alpha' = (u w' - w u') / (u^2 + w^2)
    beta' = (vt v' - v vt') cos(beta) / (u^2 + w^2)
    phi' = p + tan(theta) (q sin(phi) + r cos(phi)),  theta' = q cos(phi) - r sin(phi)
    psi' = (q sin(phi) + r cos(phi)) / cos(theta)
    p' = (c2 p + c1 r + c4 he) q + qbar S b (c3 Cl + c4 Cn)
    q' = (c5 p - c7 he) r + c6 (r^2 - p^2) + qbar S cbar c7 Cm
    r' = (c8 p - c2 r + c9 he) q + qbar S b (c4 Cl + c9 Cn)

and the navigation equations (the body velocity rotated to north, east, up). The normal and
side load factors at the pilot (``xa = 15`` ft ahead of the c.g., AeroBenchVV's outputs) are
``Nz = -(qbar S CZ / m - xa q') / g - 1`` (0 in level flight, positive pulling up) and
``Ny = (qbar S CY / m + xa r') / g``.

Every table value, breakpoint and constant is a fact of the book as AeroBenchVV lists it
(``stanleybak/AeroBenchVVPython``, ``code/aerobench/lowlevel/*.py``); the code is ours.
"""

from __future__ import annotations

import math

import numpy as np

from mtlfalsify.machine import njit
from mtlfalsify.systems.automatic_transmission import interp1, interp2

G = 32.17  # ft/s^2
RTOD = 57.29578  # the book's degrees per radian
S, B, CBAR = 300.0, 30.0, 11.32  # wing area (ft^2), span, mean chord (ft)
RM = 1.57e-3  # 1 / mass (1/slug)
HE = 160.0  # engine angular momentum (slug ft^2 / s)
C1, C2, C3, C4, C5 = -0.770, 0.02755, 1.055e-4, 1.642e-6, 0.9604
C6, C7, C8, C9 = 1.759e-2, 1.792e-5, -0.7336, 1.587e-5
XA = 15.0  # ft, where the load factors are read: the pilot's station ahead of the c.g.

ALPHA = np.arange(-10.0, 46.0, 5.0)  # deg, 12 breakpoints of every alpha table
ELEVATOR = np.array([-24.0, -12.0, 0.0, 12.0, 24.0])  # deg
BETA_ABS = np.arange(0.0, 31.0, 5.0)  # deg, |beta| of CL and CN
BETA = np.arange(-30.0, 31.0, 10.0)  # deg, beta of the control-derivative tables
THRUST_ALT = np.arange(0.0, 50001.0, 10000.0)  # ft
THRUST_MACH = np.arange(0.0, 1.01, 0.2)

# rows: ELEVATOR, columns: ALPHA
CX = np.array(
    [
        [-0.099, -0.081, -0.081, -0.063, -0.025, 0.044, 0.097, 0.113, 0.145, 0.167, 0.174, 0.166],
        [-0.048, -0.038, -0.040, -0.021, 0.016, 0.083, 0.127, 0.137, 0.162, 0.177, 0.179, 0.167],
        [-0.022, -0.020, -0.021, -0.004, 0.032, 0.094, 0.128, 0.130, 0.154, 0.161, 0.155, 0.138],
        [-0.040, -0.038, -0.039, -0.025, 0.006, 0.062, 0.087, 0.085, 0.100, 0.110, 0.104, 0.091],
        [-0.083, -0.073, -0.076, -0.072, -0.046, 0.012, 0.024, 0.025, 0.043, 0.053, 0.047, 0.040],
    ]
)
CM = np.array(
    [
        [0.205, 0.168, 0.186, 0.196, 0.213, 0.251, 0.245, 0.238, 0.252, 0.231, 0.198, 0.192],
        [0.081, 0.077, 0.107, 0.110, 0.110, 0.141, 0.127, 0.119, 0.133, 0.108, 0.081, 0.093],
        [-0.046, -0.020, -0.009, -0.005, -0.006, 0.010, 0.006, -0.001, 0.014, 0.000, -0.013, 0.032],
        [-0.174, -0.145, -0.121, -0.127, -0.129, -0.102, -0.097, -0.113, -0.087, -0.084, -0.069,
         -0.006],
        [-0.259, -0.202, -0.184, -0.193, -0.199, -0.150, -0.160, -0.167, -0.104, -0.076, -0.041,
         -0.005],
    ]
)  # fmt: skip
CZ = np.array(
    [0.770, 0.241, -0.100, -0.415, -0.731, -1.053, -1.355, -1.646, -1.917, -2.120, -2.248, -2.229]
)
# rows: BETA_ABS, columns: ALPHA
CL = np.array(
    [
        [0.0] * 12,
        [-0.001, -0.004, -0.008, -0.012, -0.016, -0.022, -0.022, -0.021, -0.015, -0.008, -0.013,
         -0.015],
        [-0.003, -0.009, -0.017, -0.024, -0.030, -0.041, -0.045, -0.040, -0.016, -0.002, -0.010,
         -0.019],
        [-0.001, -0.010, -0.020, -0.030, -0.039, -0.054, -0.057, -0.054, -0.023, -0.006, -0.014,
         -0.027],
        [0.000, -0.010, -0.022, -0.034, -0.047, -0.060, -0.069, -0.067, -0.033, -0.036, -0.035,
         -0.035],
        [0.007, -0.010, -0.023, -0.034, -0.049, -0.063, -0.081, -0.079, -0.060, -0.058, -0.062,
         -0.059],
        [0.009, -0.011, -0.023, -0.037, -0.050, -0.068, -0.089, -0.088, -0.091, -0.076, -0.077,
         -0.076],
    ]
)  # fmt: skip
CN = np.array(
    [
        [0.0] * 12,
        [0.018, 0.019, 0.018, 0.019, 0.019, 0.018, 0.013, 0.007, 0.004, -0.014, -0.017, -0.033],
        [0.038, 0.042, 0.042, 0.042, 0.043, 0.039, 0.030, 0.017, 0.004, -0.035, -0.047, -0.057],
        [0.056, 0.057, 0.059, 0.058, 0.058, 0.053, 0.032, 0.012, 0.002, -0.046, -0.071, -0.073],
        [0.064, 0.077, 0.076, 0.074, 0.073, 0.057, 0.029, 0.007, 0.012, -0.034, -0.065, -0.041],
        [0.074, 0.086, 0.093, 0.089, 0.080, 0.062, 0.049, 0.022, 0.028, -0.012, -0.002, -0.013],
        [0.079, 0.090, 0.106, 0.106, 0.096, 0.080, 0.068, 0.030, 0.064, 0.015, 0.011, -0.001],
    ]
)
# rows: BETA, columns: ALPHA
DLDA = np.array(
    [
        [-0.041, -0.052, -0.053, -0.056, -0.050, -0.056, -0.082, -0.059, -0.042, -0.038, -0.027,
         -0.017],
        [-0.041, -0.053, -0.053, -0.053, -0.050, -0.051, -0.066, -0.043, -0.038, -0.027, -0.023,
         -0.016],
        [-0.042, -0.053, -0.052, -0.051, -0.049, -0.049, -0.043, -0.035, -0.026, -0.016, -0.018,
         -0.014],
        [-0.040, -0.052, -0.051, -0.052, -0.048, -0.048, -0.042, -0.037, -0.031, -0.026, -0.017,
         -0.012],
        [-0.043, -0.049, -0.048, -0.049, -0.043, -0.042, -0.042, -0.036, -0.025, -0.021, -0.016,
         -0.011],
        [-0.044, -0.048, -0.048, -0.047, -0.042, -0.041, -0.020, -0.028, -0.013, -0.014, -0.011,
         -0.010],
        [-0.043, -0.049, -0.047, -0.045, -0.042, -0.037, -0.003, -0.013, -0.010, -0.003, -0.007,
         -0.008],
    ]
)  # fmt: skip
DLDR = np.array(
    [
        [0.005, 0.017, 0.014, 0.010, -0.005, 0.009, 0.019, 0.005, -0.000, -0.005, -0.011, 0.008],
        [0.007, 0.016, 0.014, 0.014, 0.013, 0.009, 0.012, 0.005, 0.000, 0.004, 0.009, 0.007],
        [0.013, 0.013, 0.011, 0.012, 0.011, 0.009, 0.008, 0.005, -0.002, 0.005, 0.003, 0.005],
        [0.018, 0.015, 0.015, 0.014, 0.014, 0.014, 0.014, 0.015, 0.013, 0.011, 0.006, 0.001],
        [0.015, 0.014, 0.013, 0.013, 0.012, 0.011, 0.011, 0.010, 0.008, 0.008, 0.007, 0.003],
        [0.021, 0.011, 0.010, 0.011, 0.010, 0.009, 0.008, 0.010, 0.006, 0.005, 0.000, 0.001],
        [0.023, 0.010, 0.011, 0.011, 0.011, 0.010, 0.008, 0.010, 0.006, 0.014, 0.020, 0.000],
    ]
)
DNDA = np.array(
    [
        [0.001, -0.027, -0.017, -0.013, -0.012, -0.016, 0.001, 0.017, 0.011, 0.017, 0.008, 0.016],
        [0.002, -0.014, -0.016, -0.016, -0.014, -0.019, -0.021, 0.002, 0.012, 0.016, 0.015, 0.011],
        [-0.006, -0.008, -0.006, -0.006, -0.005, -0.008, -0.005, 0.007, 0.004, 0.007, 0.006, 0.006],
        [-0.011, -0.011, -0.010, -0.009, -0.008, -0.006, 0.000, 0.004, 0.007, 0.010, 0.004, 0.010],
        [-0.015, -0.015, -0.014, -0.012, -0.011, -0.008, -0.002, 0.002, 0.006, 0.012, 0.011, 0.011],
        [-0.024, -0.010, -0.004, -0.002, -0.001, 0.003, 0.014, 0.006, -0.001, 0.004, 0.004, 0.006],
        [-0.022, 0.002, -0.003, -0.005, -0.003, -0.001, -0.009, -0.009, -0.001, 0.003, -0.002,
         0.001],
    ]
)  # fmt: skip
DNDR = np.array(
    [
        [-0.018, -0.052, -0.052, -0.052, -0.054, -0.049, -0.059, -0.051, -0.030, -0.037, -0.026,
         -0.013],
        [-0.028, -0.051, -0.043, -0.046, -0.045, -0.049, -0.057, -0.052, -0.030, -0.033, -0.030,
         -0.008],
        [-0.037, -0.041, -0.038, -0.040, -0.040, -0.038, -0.037, -0.030, -0.027, -0.024, -0.019,
         -0.013],
        [-0.048, -0.045, -0.045, -0.045, -0.044, -0.045, -0.047, -0.048, -0.049, -0.045, -0.033,
         -0.016],
        [-0.043, -0.044, -0.041, -0.041, -0.040, -0.038, -0.034, -0.035, -0.035, -0.029, -0.022,
         -0.009],
        [-0.052, -0.034, -0.036, -0.036, -0.035, -0.028, -0.024, -0.023, -0.020, -0.016, -0.010,
         -0.014],
        [-0.062, -0.034, -0.027, -0.028, -0.027, -0.027, -0.023, -0.023, -0.019, -0.009, -0.025,
         -0.010],
    ]
)  # fmt: skip
# damping derivatives, rows: CXq, CYr, CYp, CZq, Clr, Clp, Cmq, Cnr, Cnp; columns: ALPHA
DAMPING = np.array(
    [
        [-0.267, -0.110, 0.308, 1.34, 2.08, 2.91, 2.76, 2.05, 1.50, 1.49, 1.83, 1.21],
        [0.882, 0.852, 0.876, 0.958, 0.962, 0.974, 0.819, 0.483, 0.590, 1.21, -0.493, -1.04],
        [-0.108, -0.108, -0.188, 0.110, 0.258, 0.226, 0.344, 0.362, 0.611, 0.529, 0.298, -2.27],
        [-8.80, -25.8, -28.9, -31.4, -31.2, -30.7, -27.7, -28.2, -29.0, -29.8, -38.3, -35.3],
        [-0.126, -0.026, 0.063, 0.113, 0.208, 0.230, 0.319, 0.437, 0.680, 0.100, 0.447, -0.330],
        [-0.360, -0.359, -0.443, -0.420, -0.383, -0.375, -0.329, -0.294, -0.230, -0.210, -0.120,
         -0.100],
        [-7.21, -0.540, -5.23, -5.26, -6.11, -6.64, -5.69, -6.00, -6.20, -6.40, -6.60, -6.00],
        [-0.380, -0.363, -0.378, -0.386, -0.370, -0.453, -0.550, -0.582, -0.595, -0.637, -1.02,
         -0.840],
        [0.061, 0.052, 0.052, -0.012, -0.013, -0.024, 0.050, 0.150, 0.130, 0.158, 0.240, 0.150],
    ]
)  # fmt: skip
# thrust (lbf), rows: THRUST_MACH, columns: THRUST_ALT
THRUST_IDLE = np.array(
    [
        [1060.0, 670, 880, 1140, 1500, 1860],
        [635, 425, 690, 1010, 1330, 1700],
        [60, 25, 345, 755, 1130, 1525],
        [-1020, -170, -300, 350, 910, 1360],
        [-2700, -1900, -1300, -247, 600, 1100],
        [-3600, -1400, -595, -342, -200, 700],
    ]
)
THRUST_MIL = np.array(
    [
        [12680.0, 9150, 6200, 3950, 2450, 1400],
        [12680, 9150, 6313, 4040, 2470, 1400],
        [12610, 9312, 6610, 4290, 2600, 1560],
        [12640, 9839, 7090, 4660, 2840, 1660],
        [12390, 10176, 7750, 5320, 3250, 1930],
        [11680, 9848, 8050, 6100, 3800, 2310],
    ]
)
THRUST_MAX = np.array(
    [
        [20000.0, 15000, 10800, 7000, 4000, 2500],
        [21420, 15700, 11225, 7323, 4435, 2600],
        [22700, 16860, 12250, 8154, 5000, 2835],
        [24240, 18910, 13760, 9285, 5700, 3215],
        [26070, 21075, 15975, 11115, 6860, 3950],
        [28886, 23319, 18300, 13484, 8642, 5057],
    ]
)


@njit(cache=True)
def air_data(vt, alt):
    """``(Mach, qbar)`` at airspeed ``vt`` (ft/s) and altitude ``alt`` (ft), the book's ``adc``."""
    tfac = 1.0 - 0.703e-5 * alt
    temperature = 390.0 if alt >= 35000.0 else 519.0 * tfac
    rho = 2.377e-3 * tfac**4.14
    return vt / math.sqrt(1.4 * 1716.3 * temperature), 0.5 * rho * vt * vt


@njit(cache=True)
def commanded_power(throttle):
    """``tgear``: the engine power level (percent) a throttle setting in [0, 1] commands."""
    return 64.94 * throttle if throttle <= 0.77 else 217.38 * throttle - 117.38


@njit(cache=True)
def _reciprocal_time_constant(difference):
    """``rtau``: 1/s of the engine lag for a power step of ``difference`` percent."""
    if difference <= 25.0:
        return 1.0
    if difference >= 50.0:
        return 0.1
    return 1.9 - 0.036 * difference


@njit(cache=True)
def power_rate(power, command):
    """``pdot``: d pow / dt; crossing 50 % (the afterburner) goes via 60 % or 40 % at 5 /s."""
    if command >= 50.0:
        if power >= 50.0:
            return 5.0 * (command - power)
        return _reciprocal_time_constant(60.0 - power) * (60.0 - power)
    if power >= 50.0:
        return 5.0 * (40.0 - power)
    return _reciprocal_time_constant(command - power) * (command - power)


@njit(cache=True)
def thrust(power, alt, mach):
    """Thrust (lbf) at power level ``power`` (0-100 %): idle-military below 50 %, then max."""
    h = max(alt, 0.0)
    military = interp2(THRUST_MACH, THRUST_ALT, THRUST_MIL, mach, h)
    if power < 50.0:
        idle = interp2(THRUST_MACH, THRUST_ALT, THRUST_IDLE, mach, h)
        return idle + (military - idle) * power * 0.02
    maximum = interp2(THRUST_MACH, THRUST_ALT, THRUST_MAX, mach, h)
    return military + (maximum - military) * (power - 50.0) * 0.02


@njit(cache=True)
def _signum(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True)
def static_coefficients(alpha, beta, el, ail, rdr):
    """``(CX, CY, CZ, Cl, Cm, Cn)`` without the rate terms; angles and deflections in degrees."""
    dail = ail / 20.0
    drdr = rdr / 30.0
    side = _signum(beta)
    cx = interp2(ELEVATOR, ALPHA, CX, el, alpha)
    cy = -0.02 * beta + 0.021 * dail + 0.086 * drdr
    cz = interp1(ALPHA, CZ, alpha) * (1.0 - (beta / 57.3) ** 2) - 0.19 * (el / 25.0)
    cl = (
        side * interp2(BETA_ABS, ALPHA, CL, abs(beta), alpha)
        + interp2(BETA, ALPHA, DLDA, beta, alpha) * dail
        + interp2(BETA, ALPHA, DLDR, beta, alpha) * drdr
    )
    cm = interp2(ELEVATOR, ALPHA, CM, el, alpha)
    cn = (
        side * interp2(BETA_ABS, ALPHA, CN, abs(beta), alpha)
        + interp2(BETA, ALPHA, DNDA, beta, alpha) * dail
        + interp2(BETA, ALPHA, DNDR, beta, alpha) * drdr
    )
    return cx, cy, cz, cl, cm, cn


@njit(cache=True)
def plant_derivative(x, u, xd):
    """Write ``x'`` of the 13 plant states into ``xd[:13]``; return ``(Nz, Ny)`` (g).

    ``x`` holds at least the 13 states of the module docstring, ``u`` the throttle and the
    elevator, aileron and rudder deflections (deg).
    """
    vt, alpha_rad, beta_rad = x[0], x[1], x[2]
    phi, theta, psi = x[3], x[4], x[5]
    p, q, r = x[6], x[7], x[8]
    alt, power = x[11], x[12]
    alpha, beta = alpha_rad * RTOD, beta_rad * RTOD
    mach, qbar = air_data(vt, alt)
    xd[12] = power_rate(power, commanded_power(u[0]))
    thrust_force = thrust(power, alt, mach)
    cx, cy, cz, cl, cm, cn = static_coefficients(alpha, beta, u[1], u[2], u[3])
    half_span = B * 0.5 / vt
    pitch_rate = CBAR * q * 0.5 / vt
    cx += pitch_rate * interp1(ALPHA, DAMPING[0], alpha)
    cy += half_span * (
        interp1(ALPHA, DAMPING[1], alpha) * r + interp1(ALPHA, DAMPING[2], alpha) * p
    )
    cz += pitch_rate * interp1(ALPHA, DAMPING[3], alpha)
    cl += half_span * (
        interp1(ALPHA, DAMPING[4], alpha) * r + interp1(ALPHA, DAMPING[5], alpha) * p
    )
    cm += pitch_rate * interp1(ALPHA, DAMPING[6], alpha)
    cn += half_span * (
        interp1(ALPHA, DAMPING[7], alpha) * r + interp1(ALPHA, DAMPING[8], alpha) * p
    )

    cbeta = math.cos(beta_rad)
    ub = vt * math.cos(alpha_rad) * cbeta
    vb = vt * math.sin(beta_rad)
    wb = vt * math.sin(alpha_rad) * cbeta
    sth, cth = math.sin(theta), math.cos(theta)
    sph, cph = math.sin(phi), math.cos(phi)
    sps, cps = math.sin(psi), math.cos(psi)
    qs = qbar * S
    ay = RM * qs * cy
    az = RM * qs * cz
    udot = r * vb - q * wb - G * sth + RM * (qs * cx + thrust_force)
    vdot = p * wb - r * ub + G * cth * sph + ay
    wdot = q * ub - p * vb + G * cth * cph + az
    planar = ub * ub + wb * wb
    xd[0] = (ub * udot + vb * vdot + wb * wdot) / vt
    xd[1] = (ub * wdot - wb * udot) / planar
    xd[2] = (vt * vdot - vb * xd[0]) * cbeta / planar
    turn = q * sph + r * cph
    xd[3] = p + sth / cth * turn
    xd[4] = q * cph - r * sph
    xd[5] = turn / cth
    xd[6] = (C2 * p + C1 * r + C4 * HE) * q + qs * B * (C3 * cl + C4 * cn)
    xd[7] = (C5 * p - C7 * HE) * r + C6 * (r * r - p * p) + qs * CBAR * C7 * cm
    xd[8] = (C8 * p - C2 * r + C9 * HE) * q + qs * B * (C4 * cl + C9 * cn)
    # navigation: the body velocity in north, east, up axes
    xd[9] = ub * cth * cps + vb * (sph * cps * sth - cph * sps) + wb * (cph * sth * cps + sph * sps)
    xd[10] = (
        ub * cth * sps + vb * (sph * sps * sth + cph * cps) + wb * (cph * sth * sps - sph * cps)
    )
    xd[11] = ub * sth - vb * sph * cth - wb * cph * cth
    nz = -(az - XA * xd[7]) / G - 1.0
    ny = (ay + XA * xd[8]) / G
    return nz, ny
