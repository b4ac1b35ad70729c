from __future__ import annotations

import numpy as np
import pytest

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, safe_distance
from frarl.car_following.scenarios import (
    MixtureSource,
    RandomScenarios,
    Scenario,
    ScenarioPool,
    ScenarioSet,
    adversarial_scenarios,
    random_scenarios,
)
from frarl.car_following.scenarios.base import split_size
from mtlfalsify.errors import ConfigError


def tagged(n, tag, length=5):
    return ScenarioSet(np.full((n, length), float(tag)), np.full(n, float(tag)))


def test_defaults_and_indexing():
    s = ScenarioSet(np.arange(10.0).reshape(2, 5), [20.0, 30.0], v_ego0=[np.nan, 25.0])
    assert np.isnan(s.gap0).all()
    assert s.v_ego0.tolist() == [20.0, 25.0]  # NaN ego velocity = the leader's
    one = s[1]
    assert isinstance(one, Scenario)
    assert one.lead_accel.tolist() == [5, 6, 7, 8, 9]
    assert len(s[np.array([True, False])]) == 1


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros(5), [1.0]), "shape"),
        ((np.zeros((2, 5)), [1.0]), "v_lead0"),
        ((np.zeros((1, 5)), [-1.0]), ">= 0"),
        ((np.zeros((1, 5)), [1.0], None, [-1.0]), ">= 0"),
        ((np.zeros((1, 5)), [np.inf]), "finite"),
    ],
)
def test_validation(args, match):
    with pytest.raises(ConfigError, match=match):
        ScenarioSet(*args)


def test_split_sizes_match_the_paper():
    assert split_size(93_454, 0.7) == 65_417  # so the test split holds 28,037
    s = tagged(10, 1)
    s.meta["row"] = np.arange(10)
    train, test = s.split(0.7, seed=3)
    assert (len(train), len(test)) == (7, 3)
    rows = np.concatenate([train.meta["row"], test.meta["row"]])
    assert sorted(rows.tolist()) == list(range(10))  # disjoint and complete
    again, _ = s.split(0.7, seed=3)
    assert again.meta["row"].tolist() == train.meta["row"].tolist()
    with pytest.raises(ConfigError):
        s.split(1.0)


def test_save_load_round_trip(tmp_path):
    s = ScenarioSet(np.ones((3, 4), np.float32), [1.0, 2.0, 3.0], [5.0, np.nan, 7.0],
                    meta={"track": [4, 5, 6]}, name="x")  # fmt: skip
    s.save(tmp_path / "s.npz")
    back = ScenarioSet.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.lead_accel, s.lead_accel)
    np.testing.assert_array_equal(back.gap0, s.gap0)
    assert back.meta["track"].tolist() == [4, 5, 6]
    assert back.name == "x"


def test_mixture_draws_in_proportion_and_keeps_row_order():
    mix = MixtureSource([tagged(5, 1), tagged(5, 2)], [3.0, 1.0])
    out = mix.sample(4000, np.random.default_rng(0))
    share = np.mean(out.v_lead0 == 2.0)
    assert abs(share - 0.25) < 4 * np.sqrt(0.25 * 0.75 / 4000)
    np.testing.assert_array_equal(out.lead_accel[:, 0], out.v_lead0)  # rows stay consistent
    with pytest.raises(ConfigError):
        MixtureSource([tagged(1, 1)], [0.0])


def test_random_scenarios_range_hold_and_determinism():
    s = random_scenarios(50, seed=4, accel_range=(-2.0, 3.0), hold_steps=10)
    acc = s.lead_accel
    assert acc.shape == (50, 500)
    assert acc.min() >= -2.0
    assert acc.max() <= 3.0
    assert (acc[:, :10] == acc[:, :1]).all()
    assert (acc[:, 10] != acc[:, 9]).any()
    assert ((s.v_lead0 >= 15) & (s.v_lead0 <= 35)).all()
    np.testing.assert_array_equal(random_scenarios(50, seed=4, accel_range=(-2.0, 3.0),
                                                   hold_steps=10).lead_accel, acc)  # fmt: skip
    with pytest.raises(ConfigError):
        RandomScenarios(accel_range=(1.0, -1.0))


def test_adversarial_clips_accelerations_and_enforces_the_start_rule():
    acc = np.array([[-30.0, 5.0, 30.0], [0.0, 1.0, 2.0]])
    s = adversarial_scenarios([0.0, 80.0], [20.0, -3.0], acc, v_ego0=[30.0, 10.0])
    assert s.lead_accel.shape == (2, DEFAULT_PARAMS.max_steps)
    assert s.lead_accel[0, :3].tolist() == [-10.0, 5.0, 10.0]
    assert (s.lead_accel[0, 3:] == 10.0).all()  # shorter sequences hold their last value
    assert s.v_lead0.tolist() == [20.0, 0.0]  # leaders never move backwards
    assert s.gap0[0] == pytest.approx(safe_distance(30.0, 20.0))  # raised to s_safe
    assert s.gap0[1] == 80.0
    with pytest.raises(ConfigError):
        adversarial_scenarios([np.nan], [1.0], np.zeros((1, 3)))


def test_pool_is_fifo_and_samples():
    pool = ScenarioPool(capacity=3)
    with pytest.raises(ConfigError, match="empty"):
        pool.sample(1, np.random.default_rng(0))
    pool.add(tagged(2, 1))
    pool.add(tagged(2, 2))
    assert len(pool) == 3
    assert pool.scenarios.v_lead0.tolist() == [1.0, 2.0, 2.0]
    assert set(pool.sample(20, np.random.default_rng(0)).v_lead0) <= {1.0, 2.0}


def test_mixture_skips_an_empty_pool_until_it_fills():
    pool = ScenarioPool()
    mix = MixtureSource([tagged(3, 1), pool], [0.5, 0.5])
    assert set(mix.sample(50, np.random.default_rng(0)).v_lead0) == {1.0}
    pool.add(tagged(2, 2))
    assert set(mix.sample(200, np.random.default_rng(0)).v_lead0) == {1.0, 2.0}
    with pytest.raises(ConfigError, match="empty"):
        MixtureSource([ScenarioPool()], [1.0]).sample(1, np.random.default_rng(0))


def test_concatenate_needs_equal_lengths():
    joined = ScenarioSet.concatenate([tagged(2, 1), tagged(3, 2)])
    assert len(joined) == 5
    with pytest.raises(ConfigError, match="lengths"):
        ScenarioSet.concatenate([tagged(1, 1, length=5), tagged(1, 1, length=6)])


def test_fix_gaps_draws_open_gaps_once_by_the_start_rule():
    s = ScenarioSet(np.zeros((3, 5)), [20.0, 20.0, 20.0], [np.nan, 50.0, np.nan])
    fixed = s.fix_gaps(seed=1)
    assert fixed.gap0[1] == 50.0
    open_rows = fixed.gap0[[0, 2]]
    assert np.all((open_rows >= 6.0) & (open_rows <= 46.0))  # s_safe(20, 20) = 6
    np.testing.assert_array_equal(fixed.gap0, s.fix_gaps(seed=1).gap0)
    assert np.isnan(s.gap0[0])  # the original is unchanged
