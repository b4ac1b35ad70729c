from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from frarl.car_following.training.config import CarFollowingConfig
from frarl.training.config import (
    TrainConfig,
    config_from_dict,
    load_config,
    override,
    save_config,
)
from mtlfalsify.errors import ConfigError, MtlError

CONFIGS = Path(__file__).parents[3] / "configs"


def test_defaults_are_the_papers_hyper_parameters():
    cfg = config_from_dict({})
    assert cfg.ppo.learning_rate == 3e-4
    assert cfg.ppo.gae_lambda == 0.95
    assert cfg.ppo.gamma == 0.99
    assert cfg.ppo.batch_size == 128
    assert cfg.ppo.hidden_sizes == (64, 64)
    assert cfg.ppo.activation == "tanh"
    assert cfg.ppo.shared_network
    assert cfg.warmup_steps == 200_000
    assert cfg.rarl.protagonist_iterations == 10
    assert cfg.rarl.adversary_iterations == 1
    assert cfg.falsification.every_iterations == 10
    assert cfg.falsification.n_scenarios == 10
    assert cfg.falsification.method == "cross-entropy"
    assert cfg.rollout_steps == 128 * 16


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_loads(path):
    cfg = load_config(path)
    # a config named after a grid cell (ba_frarl.yaml) holds that cell; base configs of
    # sweeps (study.yaml), whose method and system the sweep sets, may hold any
    words = set(path.stem.split("_"))
    if words & {"ppo", "rarl", "frarl"}:
        assert cfg.method in words
    if words & {"ba", "acc"}:
        assert cfg.system in words


def test_shipped_grid_is_complete():
    names = {p.name for p in CONFIGS.glob("*.yaml")}
    for system in ("ba", "acc"):
        for method in ("ppo", "rarl", "frarl"):
            assert f"{system}_{method}.yaml" in names


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"metod": "ppo"}, "unknown key 'metod'; did you mean 'method'?"),
        (
            {"ppo": {"lerning_rate": 1e-3}},
            "unknown key 'ppo.lerning_rate'; did you mean 'learning_rate'?",
        ),
        ({"falsification": {"mixing": 0.5}}, "unknown key 'falsification.mixing'"),
        ({"method": "frarll"}, "method is 'frarll'; did you mean 'frarl'?"),
        ({"system": "ac"}, "system is 'ac'"),
        ({"ppo": {"n_steps": "many"}}, "ppo.n_steps must be int, got 'many'"),
        ({"ppo": {"n_steps": 12.5}}, "ppo.n_steps must be int"),
        ({"ppo": {"shared_network": 1}}, "ppo.shared_network must be bool"),
        ({"total_steps": True}, "total_steps must be int"),
        ({"ppo": 3}, "ppo must be a mapping"),
        ({"ppo": {"hidden_sizes": 64}}, "ppo.hidden_sizes must be a list"),
        ({"rarl": {"accel_bounds": [1.0]}}, "rarl.accel_bounds must have 2 entries"),
        ({"rarl": {"accel_bounds": [3.0, -3.0]}}, "rarl.accel_bounds needs lo < hi"),
        ({"falsification": {"mixing_ratio": 1.5}}, "mixing_ratio must be in [0, 1]"),
        ({"ppo": {"batch_size": 0}}, "ppo.batch_size must be in [1, 4194304]"),
        ({"warmup_steps": -1}, "warmup_steps must be in [0, "),
        ({"env": {"scenarios": "highd"}}, "needs env.highd_path"),
        ([1, 2], "must be a mapping of keys"),
    ],
)
def test_config_errors_are_clear(data, message):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, where="cfg.yaml")
    text = str(info.value)
    assert text.startswith("cfg.yaml: ")
    assert message in text
    assert isinstance(info.value, MtlError)


def test_int_is_accepted_for_float_and_lists_become_tuples():
    cfg = config_from_dict({"ppo": {"learning_rate": 1, "hidden_sizes": [32, 16]}})
    assert cfg.ppo.learning_rate == 1.0
    assert isinstance(cfg.ppo.learning_rate, float)
    assert cfg.ppo.hidden_sizes == (32, 16)


def test_optional_fields_take_none():
    cfg = config_from_dict({"falsification": {"spec": None}, "env": {"n_trajectories": 500}})
    assert cfg.falsification.spec is None
    assert cfg.env.n_trajectories == 500


def test_config_is_frozen():
    cfg = TrainConfig()
    with pytest.raises(AttributeError):
        cfg.seed = 3  # type: ignore[misc]


def test_resolved_config_round_trips(tmp_path):
    cfg = config_from_dict({"method": "rarl", "rarl": {"accel_bounds": [-8, 2]}, "seed": 4})
    path = tmp_path / "config.yaml"
    save_config(cfg, path)
    data = yaml.safe_load(path.read_text())
    assert data["ppo"]["learning_rate"] == 3e-4  # defaults are written out in full
    assert load_config(path) == cfg


def test_yaml_errors_are_located(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("method: ppo\nppo: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:\d+:\d+: invalid YAML"):
        load_config(path)
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml")


def test_override_replaces_and_revalidates():
    cfg = override(CarFollowingConfig(), seed=7, total_steps=None)
    assert cfg.seed == 7
    assert cfg.total_steps == TrainConfig().total_steps
    with pytest.raises(ConfigError, match=r"total_steps must be in \[1, "):
        override(cfg, total_steps=0)


@settings(max_examples=25, deadline=None)
@given(
    method=st.sampled_from(["ppo", "rarl", "frarl"]),
    system=st.sampled_from(["ba", "acc"]),
    lr=st.floats(1e-6, 1e-2),
    sizes=st.lists(st.integers(1, 256), min_size=1, max_size=3),
    ratio=st.floats(0.0, 1.0),
    bounds=st.tuples(st.floats(-10, -0.1), st.floats(0.1, 10)),
    every=st.integers(0, 10**6),
)
def test_any_valid_config_round_trips_through_yaml(
    tmp_path_factory, method, system, lr, sizes, ratio, bounds, every
):
    cfg = config_from_dict(
        {
            "method": method,
            "system": system,
            "ppo": {"learning_rate": lr, "hidden_sizes": sizes},
            "falsification": {"mixing_ratio": ratio, "accel_bounds": list(bounds)},
            "evaluation": {"every_steps": every},
        }
    )
    path = tmp_path_factory.mktemp("cfg") / "config.yaml"
    save_config(cfg, path)
    assert load_config(path) == cfg
