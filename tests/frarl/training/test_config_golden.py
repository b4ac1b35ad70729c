"""Every committed config loads and dumps as it did when tests/frarl/data/config_golden.json was
written (tests/frarl/data/make_config_golden.py), before the config schema split moved the
car-following keys to :mod:`frarl.car_following.training.config`: the YAML surface of the
schema.

A car-following config dumps exactly as before. A scenario env's (``env.id``) dumps without
the car-following keys (:data:`CAR_FOLLOWING_KEYS`, every one at its default in the fixture)
and with ``system: null`` where it held the unused default ``ba``: nothing else changed.
The fixture covers the shipped configs, the examples' and every committed run folder's
``config.yaml``; a shipped or example config added since must be added to it (rerun the
script), so no config escapes the check.
"""

from __future__ import annotations

import copy
import json

import pytest

from tests.frarl.data.make_config_golden import OUT, config_files, dump

GOLDEN: dict[str, dict] = json.loads(OUT.read_text())

#: The keys of a car-following config that a scenario env's config no longer has, by section.
CAR_FOLLOWING_KEYS = {
    "env": ("scenarios", "highd_path", "n_trajectories", "data_seed", "safe_distance_weight",
            "action_rate_weight", "keep_up_bonus", "standstill"),
    "rarl": ("accel_bounds",),
    "falsification": ("control_points", "interpolation", "accel_bounds", "gap_bounds",
                      "velocity_bounds", "spaces"),
}  # fmt: skip


def expected(golden: dict) -> dict:
    """What ``golden`` (a dump written before the split) dumps as after it."""
    if golden["env"]["id"] is None:
        return golden
    after = copy.deepcopy(golden)
    assert after["system"] == "ba"  # the default, never read on env.id
    after["system"] = None
    for section, keys in CAR_FOLLOWING_KEYS.items():
        for key in keys:
            del after[section][key]
    return after


def test_the_fixture_holds_every_shipped_and_example_config():
    curated = [f for f in config_files() if not f.startswith("results/")]
    assert set(curated) <= set(GOLDEN), "rerun tests/frarl/data/make_config_golden.py"
    assert sum(f.startswith("results/") for f in GOLDEN) >= 162  # the run folders' configs
    assert sum(g["env"]["id"] is not None for g in GOLDEN.values()) == 3  # the examples'


@pytest.mark.parametrize("relative", sorted(GOLDEN))
def test_a_committed_config_loads_and_dumps_as_before(relative):
    assert dump(relative) == expected(GOLDEN[relative])


def test_the_dropped_keys_are_the_car_following_sections_own():
    from frarl.car_following.training.config import (
        CarFollowingEnvConfig,
        CarFollowingFalsificationConfig,
        CarFollowingRARLConfig,
    )
    from frarl.training.config import EnvConfig, FalsificationConfig, RARLConfig

    for section, client, core in (
        ("env", CarFollowingEnvConfig, EnvConfig),
        ("rarl", CarFollowingRARLConfig, RARLConfig),
        ("falsification", CarFollowingFalsificationConfig, FalsificationConfig),
    ):
        added = {f.name for f in client.__dataclass_fields__.values()} - set(
            core.__dataclass_fields__
        )
        assert added == set(CAR_FOLLOWING_KEYS[section])
