from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from frarl.car_following.scenarios.highd import highd_split, load_highd
from mtlfalsify.errors import ConfigError

FIXTURE = Path(__file__).parents[2] / "data" / "highd"


@pytest.fixture(scope="module")
def loaded():
    return load_highd(FIXTURE, cache=False)


def test_lane_changers_and_short_tracks_are_dropped(loaded):
    pairs = list(zip(loaded.meta["recording"].tolist(), loaded.meta["track"].tolist(), strict=True))
    assert pairs == [(1, 1), (1, 2), (2, 1), (2, 2), (2, 3)]  # 01/3 changes lane, 01/4 is short


def test_first_250_frames_then_the_reversed_copy(loaded):
    k = np.arange(250)
    acc = np.asarray(loaded.lead_accel, dtype=float)
    assert acc.shape == (5, 500)
    np.testing.assert_allclose(acc[0, :250], 0.01 * k, atol=1e-6)  # frames 250..259 cut off
    np.testing.assert_allclose(acc[0, 250:], (0.01 * k)[::-1], atol=1e-6)
    assert loaded.v_lead0[0] == pytest.approx(30.0)


def test_driving_direction_one_is_sign_flipped(loaded):
    k = np.arange(250)
    acc = np.asarray(loaded.lead_accel, dtype=float)
    np.testing.assert_allclose(acc[1, :250], -0.5 + 0.002 * k, atol=1e-6)
    assert loaded.v_lead0[1] == pytest.approx(25.0)  # xVelocity was -25
    assert loaded.meta["truck"].tolist() == [False, False, False, False, True]


def test_split_sizes_and_seed():
    train = highd_split(FIXTURE, "train", seed=1, cache=False)
    test = highd_split(FIXTURE, "test", seed=1, cache=False)
    assert (len(train), len(test)) == (3, 2)
    ids = {tuple(x) for x in zip(train.meta["recording"], train.meta["track"], strict=True)}
    ids |= {tuple(x) for x in zip(test.meta["recording"], test.meta["track"], strict=True)}
    assert len(ids) == 5


def test_cache_round_trip(loaded):
    first = load_highd(FIXTURE)
    second = load_highd(FIXTURE)
    np.testing.assert_array_equal(second.lead_accel, loaded.lead_accel)
    assert second.meta["track"].tolist() == first.meta["track"].tolist()


def copy_fixture(tmp_path):
    target = tmp_path / "highd"
    shutil.copytree(FIXTURE, target)
    return target


def test_wrong_frame_rate_is_an_error(tmp_path):
    folder = copy_fixture(tmp_path)
    meta = pd.read_csv(folder / "02_recordingMeta.csv")
    meta["frameRate"] = 30
    meta.to_csv(folder / "02_recordingMeta.csv", index=False)
    with pytest.raises(ConfigError, match="frameRate 30"):
        load_highd(folder, cache=False)


def test_missing_column_and_folder_are_errors(tmp_path):
    folder = copy_fixture(tmp_path)
    tracks = pd.read_csv(folder / "01_tracks.csv").drop(columns=["xAcceleration"])
    tracks.to_csv(folder / "01_tracks.csv", index=False)
    with pytest.raises(ConfigError, match="xAcceleration"):
        load_highd(folder, cache=False)
    with pytest.raises(ConfigError, match="not a folder"):
        load_highd(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="recordingMeta"):
        load_highd(tmp_path / "empty")
