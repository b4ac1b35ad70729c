from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    OBSERVATION_SCALE,
    CarFollowingBatch,
    CarFollowingParams,
    Outcome,
    accel_to_action,
    action_to_accel,
    advance,
    place_leader,
    safe_distance,
    start_gap_floor,
)
from mtlfalsify.errors import ConfigError

DT = 0.04


def make(v_ego, v_lead, gap, lead_accel=0.0, steps=500, params=DEFAULT_PARAMS):
    n = np.size(v_ego)
    sim = CarFollowingBatch(n, params)
    acc = np.broadcast_to(np.asarray(lead_accel, float).reshape(-1, 1), (n, steps))
    sim.reset(np.atleast_1d(gap), np.atleast_1d(v_lead), np.atleast_1d(v_ego), acc)
    return sim


def test_safe_distance_eq12_by_hand():
    # (30^2 - 20^2) / 20 + 30 * 0.3 = 25 + 9
    assert safe_distance(30.0, 20.0) == pytest.approx(34.0)
    assert safe_distance(20.0, 20.0) == pytest.approx(6.0)
    assert safe_distance(10.0, 20.0) == pytest.approx(-15.0 + 3.0)


@settings(max_examples=60, deadline=None)
@given(
    v0=st.floats(0.0, 40.0),
    a=st.floats(-3.0, 3.0),
    steps=st.integers(1, 200),
)
def test_ego_constant_acceleration_matches_closed_form(v0, a, steps):
    # The ego is never clamped, so s(t) = s0 + v0 t + a t^2 / 2 and v(t) = v0 + a t exactly.
    sim = make(v0, v0 + 50.0, 500.0, lead_accel=0.0)
    for _ in range(steps):
        sim.step(np.array([a]))
    t = steps * DT
    assert sim.s_ego[0] == pytest.approx(10.0 + v0 * t + 0.5 * a * t * t, abs=1e-9)
    assert sim.v_ego[0] == pytest.approx(v0 + a * t, abs=1e-9)
    assert sim.a_ego[0] == a


@settings(max_examples=60, deadline=None)
@given(v0=st.floats(0.5, 40.0), a=st.floats(-10.0, -0.5))
def test_leader_brakes_to_a_stop_at_the_closed_form_distance(v0, a):
    sim = make(0.0, v0, 5.0, lead_accel=a)
    s0 = sim.s_lead[0]
    stop_steps = int(np.ceil(v0 / (-a) / DT)) + 3
    for _ in range(stop_steps):
        sim.step(np.array([0.0]))
    assert sim.v_lead[0] == 0.0
    assert sim.s_lead[0] == pytest.approx(s0 + v0 * v0 / (-2.0 * a), rel=1e-12, abs=1e-9)
    # once stopped, a negative command leaves it standing, and the recorded acceleration is 0
    assert sim.a_lead[0] == 0.0


def test_leader_stop_inside_a_step_records_the_average_acceleration():
    sim = make(0.0, 0.1, 5.0, lead_accel=-10.0)
    sim.step(np.array([0.0]))
    assert sim.v_lead[0] == 0.0
    assert sim.a_lead[0] == pytest.approx(-0.1 / DT)
    assert sim.s_lead[0] == pytest.approx(15.0 + 0.1**2 / 20.0)


def test_ego_braking_at_standstill_drives_backwards_and_is_reverse():
    sim = make(0.2, 20.0, 30.0)
    codes = [int(sim.step(np.array([-10.0]))[0]) for _ in range(1)]
    # 0.2 - 10 * 0.04 = -0.2 < 0: the ego is not clamped, so reverse driving is detected
    assert sim.v_ego[0] == pytest.approx(-0.2)
    assert codes == [Outcome.REVERSE]


@given(v0=st.floats(0.0, 30.0), a=st.floats(-10.0, -0.1))
@settings(max_examples=40, deadline=None)
def test_held_ego_stops_at_the_closed_form_distance_and_never_reverses(v0, a):
    held = CarFollowingParams(standstill="hold")
    sim = make(v0, 30.0, 50.0, params=held)
    s0 = sim.s_ego[0]
    codes = [int(sim.step(np.array([a]))[0]) for _ in range(int(v0 / -a / DT) + 5)]
    assert Outcome.REVERSE not in codes
    assert sim.v_ego[0] == 0.0
    assert sim.s_ego[0] == pytest.approx(s0 + v0 * v0 / (-2.0 * a))
    # at standstill the brakes hold: the recorded (effective) acceleration is 0, not a
    assert sim.a_ego[0] == 0.0


def test_hold_leaves_every_moving_step_identical_to_reverse():
    # standstill only changes steps that would cross v = 0
    rng = np.random.default_rng(3)
    accel = rng.uniform(-3.0, 3.0, size=(40, 4))
    runs = []
    for mode in ("reverse", "hold"):
        sim = make(
            np.full(4, 25.0),
            np.full(4, 25.0),
            np.full(4, 60.0),
            params=CarFollowingParams(standstill=mode),
        )
        trace = []
        for row in accel:
            sim.step(row)
            trace.append((sim.s_ego.copy(), sim.v_ego.copy(), sim.a_ego.copy()))
        runs.append(trace)
    for (s1, v1, a1), (s2, v2, a2) in zip(*runs, strict=True):
        assert np.array_equal(s1, s2)
        assert np.array_equal(v1, v2)
        assert np.array_equal(a1, a2)


def stand_leader_at(sim, gap):
    # bypass the start rule to craft a state just before an impact
    sim.s_lead[:] = sim.s_ego + gap
    sim.v_lead[:] = 0.0


def test_collision_is_gap_at_most_zero_and_takes_precedence():
    sim = make(30.0, 30.0, 20.0)
    stand_leader_at(sim, 1.0)
    code = sim.step(np.array([0.0]))
    assert sim.gap[0] == pytest.approx(1.0 - 1.2)
    assert code[0] == Outcome.COLLISION
    sim = make(25.0, 25.0, 20.0)
    stand_leader_at(sim, 1.0)  # exactly touching after the step (gap = 0) is a collision
    assert sim.step(np.array([0.0]))[0] == Outcome.COLLISION
    sim = make(0.1, 0.1, 20.0)
    stand_leader_at(sim, -1.0)  # collided and reversing at once: reported as a collision
    assert sim.step(np.array([-10.0]))[0] == Outcome.COLLISION
    assert sim.v_ego[0] < 0


def test_lane_end_and_time_limit():
    sim = make(0.0, 30.0, 580.0)  # leader's rear bumper at 590 m
    codes = [int(sim.step(np.array([0.0]))[0]) for _ in range(9)]
    assert codes[-1] == Outcome.LANE_END
    assert set(codes[:-1]) == {Outcome.RUNNING}
    sim = make(10.0, 10.0, 20.0, steps=3)  # a 3-step scenario ends after 3 steps
    codes = [int(sim.step(np.array([0.0]))[0]) for _ in range(3)]
    assert codes == [Outcome.RUNNING, Outcome.RUNNING, Outcome.TIME_LIMIT]


def test_inactive_rows_are_frozen():
    sim = make(np.array([20.0, 20.0]), np.array([20.0, 20.0]), np.array([30.0, 30.0]), 1.0)
    before = {k: v[1] for k, v in sim.signals().items()}
    sim.step(np.array([1.0, 1.0]), active=np.array([True, False]))
    after = {k: v[1] for k, v in sim.signals().items()}
    assert before == after
    assert sim.t.tolist() == [1, 0]


def test_start_rule_samples_in_the_paper_interval_and_raises_given_gaps():
    rng = np.random.default_rng(0)
    v_ego, v_lead = np.full(2000, 30.0), np.full(2000, 25.0)
    floor = safe_distance(30.0, 25.0)
    gaps = place_leader(np.full(2000, np.nan), v_ego, v_lead, DEFAULT_PARAMS, rng)
    assert gaps.min() >= floor
    assert gaps.max() <= floor + 40.0
    assert gaps.max() - gaps.min() > 39.0  # the whole interval is used
    given = place_leader(np.array([0.0, 100.0]), v_ego[:2], v_lead[:2], DEFAULT_PARAMS)
    assert given.tolist() == [pytest.approx(floor), 100.0]
    # a leader much faster than the ego: eq. (12) < 0, the 1 m floor applies
    assert start_gap_floor(10.0, 30.0, DEFAULT_PARAMS) == 1.0
    with pytest.raises(ConfigError, match="rng"):
        place_leader(np.array([np.nan]), [1.0], [1.0], DEFAULT_PARAMS)


def test_reset_places_the_ego_at_10_m_and_observes_table_one_features():
    sim = make(30.0, 20.0, 50.0)
    assert sim.s_ego[0] == 10.0
    assert sim.s_lead[0] == 60.0
    expected = np.array([50.0, 10.0, 30.0, 0.0, 0.0]) / OBSERVATION_SCALE
    np.testing.assert_allclose(sim.observe()[0], expected, rtol=1e-6)
    assert sim.observe().dtype == np.float32


def test_action_mapping_is_piecewise_linear_with_zero_at_zero():
    bounds = (-10.0, 4.0)
    np.testing.assert_allclose(
        action_to_accel([-1, -0.5, 0, 0.5, 1, 3], bounds), [-10, -5, 0, 2, 4, 4]
    )
    u = np.linspace(-1, 1, 11)
    np.testing.assert_allclose(accel_to_action(action_to_accel(u, bounds), bounds), u)


def test_advance_without_stop_is_the_exact_update():
    s, v = advance(np.array([0.0]), np.array([1.0]), np.array([-100.0]), 0.1, stop_at_zero=False)
    assert s[0] == pytest.approx(0.1 - 0.5)
    assert v[0] == pytest.approx(-9.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt": 0.0},
        {"max_steps": 0},
        {"ego_accel_bounds": (0.0, 1.0)},
        {"lead_accel_bounds": (1.0, 2.0)},
        {"min_start_gap": 0.0},
        {"standstill": "brake"},
    ],
)
def test_params_reject_meaningless_constants(kwargs):
    with pytest.raises(ConfigError):
        CarFollowingParams(**kwargs)


def test_reset_rejects_bad_input():
    sim = CarFollowingBatch(2)
    with pytest.raises(ConfigError, match="shape"):
        sim.reset([10.0, 10.0], [1.0, 1.0], [1.0, 1.0], np.zeros((3, 5)))
    with pytest.raises(ConfigError, match=">= 0"):
        sim.reset([10.0, 10.0], [-1.0, 1.0], [1.0, 1.0], np.zeros((2, 5)))
    with pytest.raises(ConfigError, match="finite"):
        sim.reset([10.0, 10.0], [1.0, 1.0], [1.0, 1.0], np.full((2, 5), np.nan))


def test_set_next_lead_accel_overrides_one_step_per_row():
    sim = make(np.array([20.0, 20.0]), np.array([20.0, 20.0]), np.array([30.0, 30.0]), 0.0)
    sim.step(np.zeros(2), active=np.array([True, False]))  # rows now at different steps
    sim.set_next_lead_accel(np.array([2.0, -30.0]))
    sim.step(np.zeros(2))
    assert sim.a_lead.tolist() == pytest.approx([2.0, -10.0])  # clipped to the bounds
    sim.step(np.zeros(2))
    assert sim.a_lead.tolist() == [0.0, 0.0]  # the scenario resumes
    assert sim.lead_accel.shape == (2, 500)
