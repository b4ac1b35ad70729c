from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.scenarios import ScenarioSet


def _constant(v_lead0, gap0=None, v_ego0=None, accel=0.0, length=500):
    v = np.atleast_1d(np.asarray(v_lead0, dtype=float))
    acc = np.broadcast_to(np.asarray(accel, dtype=float).reshape(-1, 1), (v.size, length))
    return ScenarioSet(acc.copy(), v, gap0, v_ego0)


def _feedback(obs):
    gap, dv, v = obs[:, 0] * 50.0, obs[:, 1] * 10.0, obs[:, 2] * 30.0
    accel = 0.3 * (gap - (2.0 + v)) - 1.0 * dv
    return np.clip(accel / 10.0, -1.0, 1.0).reshape(-1, 1).astype(np.float32)


@pytest.fixture
def constant_scenarios():
    """Factory: scenarios whose leader holds a constant acceleration per row."""
    return _constant


@pytest.fixture
def feedback_policy():
    """A deterministic controller on the scaled observation (gap/speed feedback)."""
    return _feedback
