import math

import numpy as np
import pytest

from mtlfalsify import cli
from mtlfalsify.errors import ConfigError
from mtlfalsify.resources import SPECS_DIR
from mtlfalsify.spec import load_all
from mtlfalsify.systems import f16, f16_aero, load_system
from mtlfalsify.systems.f16 import F16

TIMES = np.round(np.arange(1501) * 0.01, 10)
SPEC = load_all(SPECS_DIR / "arch" / "f16.mtl")["F16"]
# the ARCH harness's nominal attitude (FReaK, benchmarks/blackBox/f16/test_f16.m)
NOMINAL = {"roll": [math.pi / 4], "pitch": [-math.pi / 2 * 0.8], "yaw": [-math.pi / 4]}


def test_table_lookups_match_hand_interpolation():
    def coefficients(alpha, beta=0.0, el=0.0, ail=0.0, rdr=0.0):
        return f16_aero.static_coefficients(alpha, beta, el, ail, rdr)

    # CX(7.5 deg, -6 deg): the mean of CX(5, -12) = -0.021, CX(10, -12) = 0.016,
    # CX(5, 0) = -0.004 and CX(10, 0) = 0.032
    assert coefficients(7.5, el=-6.0)[0] == pytest.approx(0.00575, abs=1e-15)
    # CZ extrapolated below alpha = -10 from the first piece (0.770 at -10, 0.241 at -5),
    # then the elevator term -0.19 el / 25
    assert coefficients(-12.5)[2] == pytest.approx(0.770 + 0.5 * (0.770 - 0.241), abs=1e-15)
    assert coefficients(-12.5, el=5.0)[2] == pytest.approx(1.0345 - 0.038, abs=1e-15)
    # CL is odd in beta: CL(0, |beta| = 7.5) = (-0.008 - 0.017) / 2, sign flipped; DLDA(0, -7.5)
    # = -0.052 + 0.25 (-0.051 + 0.052) times ail / 20
    assert coefficients(0.0, beta=-7.5)[3] == pytest.approx(0.0125, abs=1e-15)
    assert coefficients(0.0, beta=-7.5, ail=20.0)[3] == pytest.approx(0.0125 - 0.05175, abs=1e-15)
    assert coefficients(0.0, beta=7.5)[3] == pytest.approx(-0.0125, abs=1e-15)
    assert coefficients(45.0, el=24.0)[4] == pytest.approx(-0.005, abs=1e-15)  # CM's corner
    assert coefficients(0.0, beta=2.0, ail=10.0, rdr=-15.0)[1] == pytest.approx(
        -0.04 + 0.0105 - 0.043, abs=1e-15
    )
    # thrust: idle + (mil - idle) power / 50 below 50 %; mil + (max - mil) (power - 50) / 50 above
    assert f16_aero.thrust(25.0, 0.0, 0.0) == pytest.approx(1060 + (12680 - 1060) * 0.5, rel=1e-12)
    mil, top = (12680 + 9150) / 2, (21420 + 15700) / 2  # Mach 0.2, 5000 ft
    assert f16_aero.thrust(75.0, 5000.0, 0.2) == pytest.approx(mil + (top - mil) * 0.5, rel=1e-12)
    assert f16_aero.commanded_power(0.5) == pytest.approx(32.47, rel=1e-12)
    assert f16_aero.commanded_power(1.0) == pytest.approx(100.0, rel=1e-12)
    assert f16_aero.power_rate(10.0, 45.0) == pytest.approx((1.9 - 0.036 * 35) * 35, rel=1e-12)
    assert f16_aero.power_rate(40.0, 80.0) == pytest.approx(
        20.0, rel=1e-12
    )  # via 60 %, rtau(20) = 1
    assert f16_aero.power_rate(60.0, 30.0) == pytest.approx(-100.0, rel=1e-12)  # via 40 % at 5 /s
    mach, qbar = f16_aero.air_data(500.0, 0.0)
    assert mach == pytest.approx(500 / math.sqrt(1.4 * 1716.3 * 519), rel=1e-12)
    assert qbar == pytest.approx(297.125, rel=1e-12)
    assert f16_aero.air_data(500.0, 40000.0)[0] == pytest.approx(
        500 / math.sqrt(1.4 * 1716.3 * 390), rel=1e-12
    )


def test_state_derivative_matches_the_equations_by_hand():
    # vt = 500 ft/s at sea level, alpha = beta = 0, wings level, no rates, idle power, all
    # surfaces at 0: every table is read at a breakpoint, so the numbers are the book's
    x = np.zeros(13)
    x[0] = 500.0
    xd = np.zeros(13)
    nz, ny = f16_aero.plant_derivative(x, np.zeros(4), xd)
    qs = 297.125 * 300
    mach = 500 / math.sqrt(1.4 * 1716.3 * 519)
    idle = 60 + (mach - 0.4) / 0.2 * (-1020 - 60)  # idle thrust at Mach 0.448, sea level
    assert xd[0] == pytest.approx(1.57e-3 * (qs * -0.021 + idle), rel=1e-12)  # -3.2494
    az = 1.57e-3 * qs * -0.100
    assert xd[1] == pytest.approx((32.17 + az) / 500, rel=1e-12)  # 0.036351 rad/s
    qdot = qs * 11.32 * 1.792e-5 * -0.009
    assert xd[7] == pytest.approx(qdot, rel=1e-12)  # -0.16274 rad/s^2
    assert xd[9] == pytest.approx(500.0)  # flying north, level
    assert abs(xd[11]) < 1e-12
    assert np.all(xd[[2, 3, 4, 5, 6, 8, 10]] == 0.0)  # nothing lateral, no rates
    assert xd[12] == 0.0  # idle commanded, idle held
    assert nz == pytest.approx(-(az - 15 * qdot) / 32.17 - 1, rel=1e-12)
    assert ny == 0.0


def test_lateral_derivatives_match_the_equations_by_hand():
    # the same flight with beta = 10 deg and a roll rate p = 0.1 rad/s: the sideslip tables and
    # the roll damping at breakpoints (alpha = 0, |beta| = 10)
    x = np.zeros(13)
    x[0], x[2], x[6] = 500.0, 10.0 / 57.29578, 0.1  # the book's degrees per radian
    xd = np.zeros(13)
    _, ny = f16_aero.plant_derivative(x, np.zeros(4), xd)
    qs, span = 297.125 * 300, 30.0 / (2 * 500.0)
    cy = -0.02 * 10.0 + span * -0.188 * 0.1  # CY(beta) + b / (2 vt) CYp p
    cl = -0.017 + span * -0.443 * 0.1  # CL(0, 10) + b / (2 vt) Clp p
    cn = 0.042 + span * 0.052 * 0.1  # CN(0, 10) + b / (2 vt) Cnp p
    assert xd[6] == pytest.approx(qs * 30 * (1.055e-4 * cl + 1.642e-6 * cn), rel=1e-12)
    assert xd[8] == pytest.approx(qs * 30 * (1.642e-6 * cl + 1.587e-5 * cn), rel=1e-12)
    assert xd[3] == pytest.approx(0.1, rel=1e-12)  # phi' = p, wings level
    beta = x[2]
    u, v = 500 * math.cos(beta), 500 * math.sin(beta)
    mach = 500 / math.sqrt(1.4 * 1716.3 * 519)
    udot = 1.57e-3 * (qs * -0.021 + 60 + (mach - 0.4) / 0.2 * -1080)
    vdot = -0.1 * 0.0 + 1.57e-3 * qs * cy  # p w = 0
    vtdot = (u * udot + v * vdot) / 500
    assert xd[0] == pytest.approx(vtdot, rel=1e-12)
    assert xd[2] == pytest.approx((500 * vdot - v * vtdot) * math.cos(beta) / u**2, rel=1e-12)
    rdot = xd[8]
    assert ny == pytest.approx((1.57e-3 * qs * cy + 15 * rdot) / 32.17, rel=1e-12)


def test_published_trim_is_an_equilibrium():
    # AeroBenchVV's LQR design point (getDefaultEquilibrium.m): 502 ft/s, 1000 ft,
    # alpha = theta = 0.0389 rad, power 9.0567, throttle 0.1395, elevator -0.7496 deg. Its
    # 4-digit rounding leaves residuals of this size; an error in a table or an equation would
    # leave accelerations of order 1 (compare the hand-computed state above)
    x = np.zeros(13)
    x[[0, 1, 4, 11, 12]] = 502.0, 0.0389, 0.0389, 1000.0, 9.0567
    xd = np.zeros(13)
    nz, _ = f16_aero.plant_derivative(x, np.array([0.1395, -0.7496, 0.0, 0.0]), xd)
    assert abs(xd[0]) < 1e-3  # ft/s^2 (measured -6.0e-4)
    assert abs(xd[1]) < 1e-4  # rad/s (-2.5e-5)
    assert abs(xd[7]) < 1e-4  # rad/s^2 (2.4e-5)
    assert abs(nz) < 1e-3  # g (-3.6e-4)
    assert xd[12] == pytest.approx(64.94 * 0.1395 - 9.0567)
    assert np.all(xd[[2, 3, 5, 6, 8, 10]] == 0.0)


def test_autopilot_modes_and_references():
    assert [f16.matlab_round(v) for v in (2.5, -2.5, 0.49, -0.51)] == [3.0, -3.0, 0.0, -1.0]
    x = np.zeros(16)
    x[0] = 502.0
    x[3] = math.radians(170.0)  # nearest wings-level attitude: inverted, 10 deg away
    x[6] = 0.1
    assert f16.next_mode(f16.WAIT, x, 1.99) == f16.WAIT
    assert f16.next_mode(f16.WAIT, x, 2.0) == f16.ROLL
    nz, ps, nyr, throttle = f16.references(f16.ROLL, x)
    assert ps == pytest.approx(-4 * math.radians(-10.0) - 1.2 * 0.1)
    assert nz == nyr == throttle == 0.0
    x[3], x[6] = math.radians(4.9), math.radians(0.9)  # wings level: pull while the nose is low
    x[4], x[1] = -0.2, 0.05
    assert f16.next_mode(f16.ROLL, x, 3.0) == f16.PULL
    assert f16.references(f16.PULL, x)[0] == 5.0
    x[4] = 0.06  # path angle theta - alpha > 0: level hold, in the same tick
    assert f16.next_mode(f16.WAIT, x, 2.0) == f16.LEVEL
    x[0] = 542.0
    nz, ps, _, throttle = f16.references(f16.LEVEL, x)
    assert nz == pytest.approx(-2 * 0.01 - 0.3 * x[6])
    assert ps == pytest.approx(-math.radians(4.9) - 0.3 * x[6])
    assert throttle == pytest.approx(-10.0)  # the speed hold: -0.25 (vt - 502)


def test_published_pass_and_fail_of_the_nominal_attitude():
    # "Pass at Vtg = 540; Fail at Vtg = 550" (FReaK's ARCH harness, test_f16.m): 4040 ft,
    # roll pi/4, pitch -0.4 pi, yaw -pi/4
    passing = F16(airspeed=540.0).simulate(NOMINAL, {}, TIMES)
    failing = F16(airspeed=550.0).simulate(NOMINAL, {}, TIMES)
    assert SPEC.robustness(passing)[0] > 50.0  # 81.4 ft
    assert SPEC.robustness(failing)[0] < 0.0  # -1.6 ft
    mode = passing["mode"][0]
    switches = TIMES[np.flatnonzero(np.diff(mode)) + 1]
    assert mode[0] == f16.WAIT
    assert switches[0] == 2.0
    assert list(mode[np.flatnonzero(np.diff(mode)) + 1]) == [f16.ROLL, f16.PULL, f16.LEVEL]
    pull = mode == f16.PULL
    assert 4.5 < passing["Nz"][0, pull].max() < 6.0  # the 5-g pull up
    assert abs(passing["roll"][0, pull]).max() < math.radians(5.0)


def test_batch_equals_single_runs_and_step_halving_is_small():
    space = F16().default_search_space()
    x0, inputs = space.decode(np.random.default_rng(7).random((4, space.dim)))
    batch = F16().simulate(x0, inputs, space.times)
    for i in range(4):
        one = F16().simulate({k: v[i : i + 1] for k, v in x0.items()}, {}, space.times)
        for name in batch.names:
            np.testing.assert_array_equal(one[name][0], batch[name][i])
    fine = F16(max_step=f16.TICK / 2).simulate(x0, inputs, space.times)
    # measured 3.4e-4 ft at most on 64 random attitudes; the box's lowest altitude is 30.8 ft
    assert np.abs(fine["altitude"] - batch["altitude"]).max() < 2e-3
    np.testing.assert_array_equal(fine["mode"], batch["mode"])


def test_the_box_corner_is_the_closest_call():
    # our model's lowest altitude over the ARCH box (not a published figure): steepest dive,
    # widest bank, any heading; above the ground, so the spec holds there
    space = F16().default_search_space()
    x0, inputs = space.decode(np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.5, 0.5, 0.5]]))
    rho = SPEC.robustness(F16().simulate(x0, inputs, space.times))
    assert rho[0] == pytest.approx(30.786, abs=0.01)
    assert rho[1] == rho[0]  # the heading does not enter the dynamics
    assert rho[2] > 200.0
    assert F16(altitude=2338.0).simulate(x0, inputs, space.times)["altitude"].min() < 0


def test_search_space_and_errors():
    system = load_system("f16")
    space = system.default_search_space()
    assert space.dim == 3
    assert space.inputs == {}
    assert space.horizon == 15.0
    assert space.times.size == 1501
    assert space.initial["roll"] == pytest.approx((0.2 * math.pi, 0.28333333 * math.pi))
    assert space.initial["pitch"] == pytest.approx((-0.4 * math.pi, -0.35 * math.pi))
    assert space.initial["yaw"] == pytest.approx((-0.375 * math.pi, -0.125 * math.pi))
    with pytest.raises(ConfigError, match="no input signals"):
        system.simulate(NOMINAL, {"u": np.zeros((1, 3))}, TIMES[:3])
    with pytest.raises(ConfigError, match=r"missing \['yaw'\], unknown \['speed'\]"):
        system.simulate({"roll": [0.0], "pitch": [0.0], "speed": [1.0]}, {}, TIMES[:3])
    with pytest.raises(ConfigError, match="pitch must lie strictly within"):
        system.simulate({**NOMINAL, "pitch": [-math.pi / 2]}, {}, TIMES[:3])
    with pytest.raises(ConfigError, match="one shape"):
        system.simulate({**NOMINAL, "yaw": [0.0, 1.0]}, {}, TIMES[:3])
    with pytest.raises(ConfigError, match="finite"):
        system.simulate({**NOMINAL, "roll": [math.nan]}, {}, TIMES[:3])
    with pytest.raises(ConfigError, match="starts at 0"):
        system.simulate(NOMINAL, {}, TIMES[1:4])
    with pytest.raises(ConfigError, match="airspeed must lie"):
        F16(airspeed=100.0).simulate(NOMINAL, {}, TIMES[:3])
    with pytest.raises(ConfigError, match="altitude must lie"):
        F16(altitude=math.inf).simulate(NOMINAL, {}, TIMES[:3])
    # a stall at 50 000 ft and 300 ft/s: alpha leaves the tables' range, the states blow up
    stall = {"roll": [0.85], "pitch": [-0.63], "yaw": [0.0]}
    with pytest.raises(ConfigError, match="run 0 diverged"):
        F16(altitude=50000.0, airspeed=300.0).simulate(stall, {}, np.linspace(0.0, 30.0, 3001))
    with pytest.raises(ConfigError, match="max_step"):
        F16(max_step=0.0).simulate(NOMINAL, {}, TIMES[:3])
    assert SPEC.signals == {"altitude"}


def test_cli_runs_f16_and_refuses_an_instance(capsys):
    argv = ["falsify", "--no-progress", "--system", "f16", "--spec"]
    argv.append(str(SPECS_DIR / "arch" / "f16.mtl"))
    assert cli.main([*argv, "--budget", "20"]) == 0
    out = capsys.readouterr().out
    assert "falsified 0/1 runs" in out
    assert cli.main([*argv, "--budget", "20", "--instance", "2"]) == 2
    assert "takes no instance argument" in capsys.readouterr().err
