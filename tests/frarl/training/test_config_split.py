"""Issue 25.10: the config schema is the core's, with a client's subclass per built-in system.

A mapping on a scenario env (``env.id``) loads as the core's :class:`TrainConfig`, whose
sections have no car-following key: one is an unknown key, located, exit 2 from the CLI. A
mapping on a built-in system (``system``, or neither) loads as the system's class
(:data:`frarl.registration.SYSTEM_CONFIGS`), one test each way for what the picking refuses.
"""

from __future__ import annotations

import dataclasses

import pytest

from frarl.car_following.training.config import (
    CarFollowingConfig,
    CarFollowingEnvConfig,
    CarFollowingFalsificationConfig,
    CarFollowingRARLConfig,
)
from frarl.car_following.training.world import CarFollowingWorld
from frarl.cli import main
from frarl.training import config as core
from frarl.training.config import TrainConfig, config_class, config_from_dict, override
from frarl.training.world import World, world_of
from mtlfalsify.errors import ConfigError

PENDULUM = {"id": "frarl/Pendulum-v0"}


@pytest.mark.parametrize(
    ("data", "cls"),
    [
        ({"env": PENDULUM}, TrainConfig),
        ({"env": {**PENDULUM, "n_envs": 2}, "method": "ppo"}, TrainConfig),
        ({}, CarFollowingConfig),
        ({"system": "acc"}, CarFollowingConfig),
        ({"env": {"id": None, "standstill": "hold"}}, CarFollowingConfig),
        ({"system": "bx"}, TrainConfig),  # refused by the core's check, at its line
        ({"system": 5}, TrainConfig),
    ],
)
def test_the_class_follows_env_id_and_system(data, cls):
    assert config_class(data) is cls


def test_a_scenario_env_config_has_the_cores_sections():
    cfg = config_from_dict({"method": "ppo", "env": PENDULUM})
    assert type(cfg) is TrainConfig
    assert type(cfg.env) is core.EnvConfig
    assert type(cfg.rarl) is core.RARLConfig
    assert type(cfg.falsification) is core.FalsificationConfig
    assert cfg.system is None
    assert type(world_of(cfg)) is World


def test_a_car_following_config_has_the_clients_sections():
    cfg = config_from_dict({"system": "acc", "env": {"standstill": "hold"}})
    assert type(cfg) is CarFollowingConfig
    assert type(cfg.env) is CarFollowingEnvConfig
    assert type(cfg.rarl) is CarFollowingRARLConfig
    assert type(cfg.falsification) is CarFollowingFalsificationConfig
    assert (cfg.system, cfg.env.standstill) == ("acc", "hold")
    assert type(world_of(cfg)) is CarFollowingWorld
    assert [f.name for f in dataclasses.fields(cfg)][:2] == ["method", "system"]  # as before


@pytest.mark.parametrize(
    ("key", "value", "section"),
    [
        ("standstill", "hold", "env"),
        ("scenarios", "highd", "env"),
        ("keep_up_bonus", 0.1, "env"),
        ("accel_bounds", [-3.0, 3.0], "rarl"),
        ("gap_bounds", [0.0, 10.0], "falsification"),
        ("spaces", ["rich"], "falsification"),
    ],
)
def test_a_car_following_key_on_a_scenario_env_is_an_unknown_key(tmp_path, key, value, section):
    data = {"env": dict(PENDULUM), section: {key: value}} if section != "env" else {}
    data = data or {"env": {**PENDULUM, key: value}}
    suggestion = r"(; did you mean '\w+'\?)?"  # spaces -> space, the core's own key
    with pytest.raises(
        ConfigError, match=rf"^c\.yaml: unknown key '{section}\.{key}'{suggestion} \("
    ):
        config_from_dict(data, where="c.yaml")


def test_frarl_train_refuses_a_car_following_key_on_env_id_at_its_line(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text("method: ppo\nenv:\n  id: frarl/Pendulum-v0\n  standstil: hold\n")
    assert main(["train", str(path), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"{path}:4: unknown key 'env.standstil'" in err
    assert "valid keys in env: n_envs, id, kwargs" in err
    assert "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_a_run_on_both_or_neither_is_refused():
    with pytest.raises(
        ConfigError, match=r"system \('ba'\) and env.id \('frarl/Pendulum-v0'\) are"
    ):
        config_from_dict({"system": "ba", "env": PENDULUM})
    with pytest.raises(ConfigError, match=r"env.id is not given, nor a system: a run is on a"):
        config_from_dict({"system": None})
    with pytest.raises(ConfigError, match=r"env.id is not given, nor a system"):
        override(TrainConfig(), seed=1)  # the core's defaults name no env
    with pytest.raises(ConfigError, match=r"system is 'ba', whose runs have the client's config"):
        override(TrainConfig(system="ba"), seed=1)  # no car-following keys: not a ba run
    with pytest.raises(ConfigError, match=r"system is 'acx'; did you mean 'acc'\? \(allowed: ba,"):
        config_from_dict({"system": "acx"})


def test_a_system_whose_client_cannot_be_imported_is_a_located_error(monkeypatch):
    def blocked(system):
        raise ImportError(f"no module named 'client_of_{system}'")

    monkeypatch.setattr(core, "system_config", blocked)
    with pytest.raises(
        ConfigError,
        match=r"^c\.yaml: system is 'ba' \(the default: the config names no env.id\), whose "
        r"client cannot be imported: no module named 'client_of_ba'$",
    ):
        config_from_dict({"method": "ppo"}, where="c.yaml")
    with pytest.raises(ConfigError, match=r"system is 'acc', whose client cannot be imported"):
        config_from_dict({"system": "acc"})
    assert type(config_from_dict({"env": PENDULUM})) is TrainConfig  # the core needs none


def test_the_schema_extends_the_cores_tables():
    ours, theirs = CarFollowingConfig.SCHEMA, TrainConfig.SCHEMA
    assert dict(ours.ranges).items() >= dict(theirs.ranges).items()
    assert dict(ours.choices).items() >= dict(theirs.choices).items()
    assert set(ours.path_strings) == {*theirs.path_strings, "env.highd_path"}
    assert dict(ours.path_keys) == {**theirs.path_keys, "env.highd_path": "folder"}
    assert theirs.intervals == ()
    assert "falsification.spaces" in ours.non_empty
    assert "falsification.spaces" not in theirs.non_empty


def test_each_world_prints_its_own_metrics_line():
    user = {"n_episodes": 3, "spec": "upright", "violation_rate": 0.5, "mean_robustness": 0.25,
            "min_robustness": -1.0, "mean_return": -2.5}  # fmt: skip
    assert World().metrics_line("test", user) == (
        "  test: 3 episodes, upright violated in 50.000%, robustness mean 0.25 min -1, "
        "mean return -2.5000"
    )
    car = {"n_episodes": 4, "collision_rate": 0.25, "reverse_rate": 0.0, "mean_reward": -1.5,
           "mean_safe_distance_violations": 2.0}  # fmt: skip
    assert CarFollowingWorld().metrics_line("random", car) == (
        "random: 4 episodes, collisions 25.000%, reverse 0.000%, mean reward -1.5000, "
        "safe-distance violations 2.00 steps/episode"
    )


CONFIG_MODULES = ["frarl.training.config", "frarl.training.config_ranges"]
CONFIG_MODULES += ["frarl.car_following.training.config"]


@pytest.mark.parametrize("name", CONFIG_MODULES)
def test_the_config_modules_docstring_examples_run(name):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0
    assert result.failed == 0


# -- a scenario env's run folder written before the split --------------------------------
def pre_split_pendulum_config():
    """The pendulum example as a run wrote it before the split (the golden fixture's dump)."""
    import json

    import yaml

    from tests.frarl.data.make_config_golden import OUT

    old = json.loads(OUT.read_text())["frarl/examples/pendulum.yaml"]
    assert old["system"] == "ba"
    assert "standstill" in old["env"]  # the car-following keys every run wrote
    text = json.dumps(old).replace("<repo>", str(core.Path(__file__).resolve().parents[3]))
    return yaml.safe_load(text)


def test_a_scenario_env_run_written_before_the_split_still_loads(tmp_path):
    import yaml

    from frarl.training.run_folder import RunFolder
    from tests.frarl.data.make_config_golden import ROOT

    (tmp_path / "config.yaml").write_text(yaml.safe_dump(pre_split_pendulum_config()))
    cfg = RunFolder(tmp_path).read_config()
    assert type(cfg) is TrainConfig
    assert cfg.system is None
    assert cfg == core.load_config(ROOT / "frarl/examples/pendulum.yaml")
    # a user's config is not a run folder's: the same keys there are refused
    with pytest.raises(ConfigError, match="unknown key"):
        core.load_config(tmp_path / "config.yaml")


def test_a_pre_split_key_off_its_default_is_refused_at_its_line(tmp_path):
    import yaml

    from frarl.training.run_folder import RunFolder

    old = pre_split_pendulum_config()
    old["env"]["standstill"] = "hold"  # no run wrote this: something edited the file
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    with pytest.raises(ConfigError, match=r"config\.yaml:\d+: unknown key .env\.standstill."):
        RunFolder(tmp_path).read_config()


def test_a_current_or_car_following_mapping_passes_through_unchanged():
    current = core.config_to_dict(TrainConfig(env=core.EnvConfig(id="frarl/Pendulum-v0")))
    assert core.without_pre_split_keys(current) is current
    following = {"system": "ba", "env": {"standstill": "reverse"}}
    assert core.without_pre_split_keys(following) is following
