"""Differential test: the batched rollout against a scalar, step-by-step reference written from
the definitions (paper eqs. 12-14, the integration rules of docs/frarl.md)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from frarl.car_following.envs.rollout import rollout
from frarl.car_following.scenarios import ScenarioSet

DT, A_MAX, DELTA, LANE = 0.04, 10.0, 0.3, 600.0
SCALE = np.array([50.0, 10.0, 30.0, 10.0, 10.0], dtype=np.float32)


def s_safe(v_f, v_l):
    return (v_f * v_f - v_l * v_l) / (2 * A_MAX) + v_f * DELTA


def reward(system, failed, gap, safe, v_e, v_l):
    if failed:
        return -1.0
    if system == "ba":
        return 0.0
    if gap < safe:
        return -0.1 * math.exp(-5 * gap / safe)
    if v_e < v_l:
        return -0.05 * math.exp(-5 * v_e / v_l)
    return 0.0


def reference_episode(system, policy, gap0, v_l, v_e, accel):
    """One episode, scalars only: returns (return, outcome, steps, violations, gap trace)."""
    gap0 = max(gap0, s_safe(v_e, v_l), 1.0)
    s_e, s_l, a_e, a_l = 10.0, 10.0 + gap0, 0.0, 0.0
    total, violations, gaps = 0.0, 0, [gap0]
    for k in range(min(len(accel), 500)):
        obs = np.array([[s_l - s_e, v_e - v_l, v_e, a_l, a_e]], dtype=np.float32) / SCALE
        u = float(np.clip(policy(np.clip(obs, -50, 50))[0, 0], -1.0, 1.0))
        a = 10.0 * u  # symmetric default bounds: piecewise linear = linear
        cmd = min(max(float(accel[k]), -10.0), 10.0)
        s_e, v_e = s_e + v_e * DT + 0.5 * a * DT * DT, v_e + a * DT
        if v_l + cmd * DT < 0:  # the leader stops inside the step and stays
            s_l, new_v = s_l + v_l * v_l / (-2.0 * cmd), 0.0
        else:
            s_l, new_v = s_l + v_l * DT + 0.5 * cmd * DT * DT, v_l + cmd * DT
        a_l, v_l, a_e = (new_v - v_l) / DT, new_v, a
        gap = s_l - s_e
        gaps.append(gap)
        safe = s_safe(v_e, v_l)
        collision, reverse = gap <= 0, v_e < 0
        total += reward(system, collision or reverse, gap, safe, v_e, v_l)
        violations += gap < safe
        if collision:
            return total, "collision", k + 1, violations, gaps
        if reverse:
            return total, "reverse", k + 1, violations, gaps
        if s_l >= LANE:
            return total, "lane_end", k + 1, violations, gaps
    return total, "time_limit", min(len(accel), 500), violations, gaps


@settings(max_examples=40, deadline=None)
@given(
    system=st.sampled_from(["ba", "acc"]),
    weights=st.lists(st.floats(-3, 3), min_size=6, max_size=6),
    rows=st.lists(
        st.tuples(st.floats(0, 600), st.floats(0, 40), st.floats(0, 40)), min_size=1, max_size=5
    ),
    length=st.integers(1, 80),
    data=st.data(),
)
def test_batched_rollout_matches_the_scalar_reference(system, weights, rows, length, data):
    w = np.array(weights[:5], dtype=np.float32).reshape(5, 1)
    b = np.float32(weights[5])

    def policy(obs):
        # Elementwise in a fixed order, so a row's action does not depend on the batch size
        # (a BLAS matmul may sum in a different order for B rows than for one).
        z = b + obs[:, 0] * w[0, 0]
        for j in range(1, 5):
            z = z + obs[:, j] * w[j, 0]
        return np.tanh(z)[:, None]

    accel = np.array(
        [data.draw(st.lists(st.floats(-12, 12), min_size=length, max_size=length)) for _ in rows]
    )
    gap0, v_l, v_e = (np.array(col) for col in zip(*rows, strict=True))
    result = rollout(system, policy, ScenarioSet(accel, v_l, gap0, v_e), record=True)
    for i in range(len(rows)):
        ret, outcome, steps, violations, gaps = reference_episode(
            system, policy, gap0[i], v_l[i], v_e[i], accel[i]
        )
        assert result.outcome_names()[i] == outcome
        assert result.steps[i] == steps
        assert result.safe_distance_violations[i] == violations
        assert math.isclose(result.returns[i], ret, rel_tol=1e-9, abs_tol=1e-12)
        np.testing.assert_allclose(result.trace["gap"][i, : steps + 1], gaps, rtol=1e-9, atol=1e-9)
        # after the end the gap holds its terminal value
        assert np.all(result.trace["gap"][i, steps:] == result.trace["gap"][i, steps])
