from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.scenarios.synthetic import (
    NaturalisticModel,
    cache_root,
    generate_naturalistic,
    naturalistic_split,
)
from mtlfalsify.errors import ConfigError

N = 3000


@pytest.fixture(scope="module")
def sample():
    return generate_naturalistic(N, seed=11)


def test_deterministic_from_the_seed(sample):
    again = generate_naturalistic(N, seed=11)
    np.testing.assert_array_equal(again.lead_accel, sample.lead_accel)
    np.testing.assert_array_equal(again.v_lead0, sample.v_lead0)
    other = generate_naturalistic(50, seed=12)
    assert not np.array_equal(other.lead_accel, sample.lead_accel[:50])


def test_speed_distribution_matches_the_calibration(sample):
    m = NaturalisticModel()
    truck = sample.meta["truck"]
    assert abs(truck.mean() - m.truck_share) < 4 * np.sqrt(0.18 * 0.82 / N)
    assert sample.v_lead0[~truck].mean() == pytest.approx(33.0, abs=0.3)
    assert sample.v_lead0[truck].mean() == pytest.approx(24.0, abs=0.3)
    assert sample.v_lead0[~truck].std() == pytest.approx(4.5, abs=0.3)
    lo, hi = m.speed_limits
    assert sample.v_lead0.min() >= lo
    assert sample.v_lead0.max() <= hi


def test_accelerations_are_small_and_smooth_outside_braking_events(sample):
    calm = np.asarray(sample.lead_accel[~sample.meta["brake_event"]], dtype=float)
    # speed feedback lowers the std a little below the 0.3 m/s^2 of the noise process
    assert 0.2 < calm.std() < 0.32
    assert np.mean(np.abs(calm) < 0.5) > 0.9
    jerk = np.diff(calm, axis=1) / 0.04
    assert jerk.std() < 0.5  # smooth: a bare OU process at 25 Hz would give about 1.5
    assert calm.min() > -3.0  # hard braking happens only in events


def test_braking_event_rate_and_depth(sample):
    event = sample.meta["brake_event"]
    assert abs(event.mean() - 0.05) < 4 * np.sqrt(0.05 * 0.95 / N)
    minima = np.asarray(sample.lead_accel[event], dtype=float).min(axis=1)
    assert np.mean(minima < -3.0) > 0.95
    assert minima.min() >= -8.0 - 1.0


def test_split_is_cached_and_memory_mapped(tmp_path):
    train = naturalistic_split("train", n=40, seed=5)
    test = naturalistic_split("test", n=40, seed=5)
    assert (len(train), len(test)) == (28, 12)
    assert isinstance(train.lead_accel, np.memmap)
    folders = list(cache_root().glob("naturalistic-*"))
    assert len(folders) == 1
    assert (folders[0] / "done").is_file()
    fresh = naturalistic_split("train", n=40, seed=5, cache=False)
    np.testing.assert_array_equal(np.asarray(train.lead_accel), fresh.lead_accel)
    other = naturalistic_split("train", n=40, seed=5, model=NaturalisticModel(accel_std=0.4))
    assert len(list(cache_root().glob("naturalistic-*"))) == 2  # parameters are in the key
    assert not np.array_equal(np.asarray(other.lead_accel), np.asarray(train.lead_accel))
    with pytest.raises(ConfigError, match="unknown split"):
        naturalistic_split("val", n=40)
