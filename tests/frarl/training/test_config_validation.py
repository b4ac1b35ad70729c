"""Issue 10 items 5 and 14: every bad config value is a located ConfigError at load time."""

from __future__ import annotations

import dataclasses
import typing

import pytest

from frarl.car_following.training.config import CarFollowingConfig
from frarl.training.config import (
    TrainConfig,
    config_from_dict,
    load_config,
    override,
)
from mtlfalsify.errors import ConfigError


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("env:\n  n_trajectories: 0\n", ":2: env.n_trajectories must be in [2, 1000000]"),
        ("ppo:\n  clip_range: -1\n", ":2: ppo.clip_range must be in (0, 1]"),
        ("ppo:\n  hidden_sizes: [0, 64]\n", ":2: ppo.hidden_sizes must be in [1, 4096]"),
        ("ppo:\n  hidden_sizes: []\n", ":2: ppo.hidden_sizes needs at least one entry"),
        ("ppo:\n  gamma: 5.0\n", ":2: ppo.gamma must be in [0, 1]"),
        ("ppo:\n  gamma: .nan\n", ":2: ppo.gamma must be in [0, 1]"),
        ("ppo:\n  learning_rate: .inf\n", ":2: ppo.learning_rate must be in (0, 1]"),
        ("ppo:\n  vf_coef: -.inf\n", ":2: ppo.vf_coef must be >= 0"),
        ("ppo:\n  device: quantum\n", ":2: ppo.device is 'quantum': not a torch device"),
        ("seed: -1\n", ":1: seed must be in [0, 4294967295] (a seed is an unsigned 32-bit"),
        ("rarl:\n  accel_bounds: [-.inf, 3]\n", ":2: rarl.accel_bounds must be finite"),
        ("method: ppo\nmethod: frarl\n", ":2:1: invalid YAML: duplicate key 'method'"),
        ("ppo:\n  gamma: 0.9\n  n_steps: 4\n  gamma: 0.5\n", ":4:3: invalid YAML: duplicate key"),
        (
            "falsification:\n  method: gradiant\n",
            ":2: falsification.method: unknown falsifier 'gradiant'; did you mean 'gradient'?",
        ),
        (
            "falsification:\n  method: cross-entropy\n  options:\n    popsize: 3\n",
            ":3: falsification.options: falsifier 'cross-entropy' has no option 'popsize'",
        ),
        (
            "falsification:\n  method: gradient\n  options: {learning_rate: fast}\n",
            ":3: falsification.options: falsifier 'gradient': option 'learning_rate' must be a",
        ),
        (
            "method: frarl\ntotal_steps: 1000\nwarmup_steps: 5000\n",
            "total_steps (1000) must exceed warmup_steps (5000) for method frarl",
        ),
    ],
)
def test_bad_values_are_rejected_at_their_line(tmp_path, text, message):
    path = tmp_path / "cfg.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(str(path) + ":")
    assert message in str(info.value)


def test_exponent_floats_are_floats(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_text("ppo:\n  learning_rate: 1e-3\n  ent_coef: 2E-2\nseed: 12\n")
    cfg = load_config(path)
    assert cfg.ppo.learning_rate == 1e-3
    assert cfg.ppo.ent_coef == 0.02
    assert cfg.seed == 12  # ints stay ints


def test_latin1_config_is_located(tmp_path):
    path = tmp_path / "cfg.yaml"
    path.write_bytes("method: ppo\n# caf\u00e9\n".encode("latin-1"))
    with pytest.raises(ConfigError, match=r"cfg\.yaml:2:6: not UTF-8 \(byte 0xe9\)"):
        load_config(path)


def test_rarl_at_exactly_the_warmup_is_refused_and_ppo_is_not():
    with pytest.raises(ConfigError, match="must exceed warmup_steps"):
        config_from_dict({"method": "rarl", "total_steps": 100, "warmup_steps": 100})
    assert config_from_dict({"method": "ppo", "total_steps": 100, "warmup_steps": 100})


def test_override_names_the_command_line_flag():
    cfg = config_from_dict({"method": "frarl", "total_steps": 10_000, "warmup_steps": 5000})
    labels = {"total_steps": "--steps", "seed": "--seed"}
    with pytest.raises(ConfigError, match=r"^command line: --steps must be in \[1, \d+\] .*got 0$"):
        override(cfg, where="command line", labels=labels, total_steps=0)
    with pytest.raises(ConfigError, match=r"^command line: --seed must be in \[0, "):
        override(cfg, where="command line", labels=labels, seed=-1)
    with pytest.raises(ConfigError, match=r"--steps \(4000\) must exceed warmup_steps \(5000\)"):
        override(cfg, where="command line", labels=labels, total_steps=4000)


def _numeric_keys(cls: type, prefix: str = "") -> list[str]:
    keys = []
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        kind = hints[field.name]
        if dataclasses.is_dataclass(kind):
            keys += _numeric_keys(kind, f"{prefix}{field.name}.")
        elif {int, float} & set(typing.get_args(kind) or (kind,)) and kind is not bool:
            keys.append(prefix + field.name)
    return keys


@pytest.mark.parametrize("cls", [TrainConfig, CarFollowingConfig])
def test_every_numeric_field_has_a_range(cls):
    ranges = cls.SCHEMA.ranges
    missing = [k for k in _numeric_keys(cls) if k not in ranges]
    assert not missing, f"add these to {cls.__name__}.SCHEMA.ranges: {missing}"
    assert "ppo.hidden_sizes" in ranges  # tuple entries count
    assert ("falsification.accel_bounds" in ranges) == (cls is CarFollowingConfig)


def test_every_default_is_in_range():
    config_from_dict({})  # the defaults themselves validate


_USER_SPACE = """env:
  id: frarl/Pendulum-v0
method: frarl
falsification:
  spec: frarl/examples/pendulum.mtl
  space:
    horizon: 5
    dt: 0.05
    inputs:
      gust:
        bounds: [-3, 3]
        control_points: {k}
"""


@pytest.mark.parametrize(
    ("k", "message"),
    [
        ("abc", ":12: falsification.space.inputs.gust.control_points must be an integer"),
        ("1000000000", ":12: falsification.space.inputs.gust.control_points is 1,000,000,000"),
        ("[2]", ":12: falsification.space.inputs.gust.control_points must be an integer"),
    ],
)
def test_a_user_env_search_space_is_built_when_the_config_loads(tmp_path, k, message):
    # it was built only when training started: control_points: abc was an exit-3 ValueError
    path = tmp_path / "cfg.yaml"
    path.write_text(_USER_SPACE.format(k=k), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert message in str(info.value)
