"""A hostile audit of ``frarl train CFG``'s config loading: every bad file is a located exit 2.

Alias bombs, recursive anchors and deep nesting are refused while the YAML is composed
(counted, never timed); odd tags and values no tag can read are errors at their line; every
field is type-checked, sizes have upper bounds, strings have lengths; ``device: cuda`` needs
CUDA; a car-following run refuses ``env.kwargs``; an empty config is refused; a non-spec
file named as the spec is never echoed.
"""

from __future__ import annotations

import dataclasses
import datetime
import sys
import typing

import pytest
import yaml

from frarl.car_following.training.config import CarFollowingConfig
from frarl.cli import main
from frarl.training import config_yaml
from frarl.training.config import config_from_dict, load_config
from frarl.training.config_ranges import MAX_LAYERS, MAX_NAME_CHARS, MAX_PATH_CHARS
from frarl.training.config_yaml import MAX_YAML_DEPTH, ConfigLoader, parse_config_yaml
from mtlfalsify.errors import ConfigError

pytestmark = pytest.mark.timeout(120)  # a hang guard: a bomb that expands would run for minutes


def bomb(levels: int = 8, width: int = 9, indent: str = "") -> str:
    """The audit's billion-laughs: ``levels`` lists, each of ``width`` aliases of the last."""
    rows = [f"{indent}a0: &a0 [{', '.join(['1'] * width)}]"]
    for i in range(1, levels + 1):
        rows.append(f"{indent}a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(rows) + "\n"


def write(tmp_path, text: str, name: str = "cfg.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def refused(path) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return str(info.value)


# -- 1. YAML bounds ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "line"),
    [
        (bomb(), 6),  # a5 is the first alias whose expansion passes 100,000 nodes
        ("env:\n  kwargs:\n" + bomb(indent="    "), 8),
    ],
    ids=["top-level", "env.kwargs"],
)
def test_alias_bomb_is_refused_while_composing(tmp_path, monkeypatch, text, line):
    assert len(bomb().encode()) < 1000  # the audit's 735-byte class of file

    def never(*args, **kwargs):
        raise AssertionError("a bomb reached the constructor")

    monkeypatch.setattr(ConfigLoader, "construct_document", never)
    path = write(tmp_path, text)
    message = refused(path)
    assert message.startswith(f"{path}:{line}:")
    assert "expands to more than 100,000 nodes" in message


def test_the_bomb_is_refused_after_bounded_work(monkeypatch):
    """Counting, not timing: composition stops within MAX_YAML_NODES (+ one alias) nodes."""
    composed = []
    original = ConfigLoader._count

    def count(self, nodes, mark):
        composed.append(nodes)
        original(self, nodes, mark)

    monkeypatch.setattr(ConfigLoader, "_count", count)
    with pytest.raises(ConfigError, match="expands to more than"):
        parse_config_yaml(bomb(), "bomb.yaml")
    assert len(composed) < 200  # events read: 10 scalars, 9 lists of 9 aliases, 18 keys ...
    assert sum(composed) <= config_yaml.MAX_YAML_NODES + 66_430  # + the alias that crossed


def test_node_budget_counts_aliases_at_their_expanded_size(monkeypatch):
    monkeypatch.setattr(config_yaml, "MAX_YAML_NODES", 12)
    # root map, key a, list of 3 (4 nodes), key b, alias *x (4) = 11
    assert parse_config_yaml("a: &x [1, 2, 3]\nb: *x\n")[0] == {"a": [1, 2, 3], "b": [1, 2, 3]}
    with pytest.raises(ConfigError, match=r"<s>:3:4: invalid YAML: the document expands"):
        parse_config_yaml("a: &x [1, 2, 3]\nb: *x\nc: *x\n", "<s>")


def test_aliases_and_merge_keys_stay_usable(tmp_path):
    text = (
        "method: rarl\n"
        "rarl: {accel_bounds: &bounds [-8, 2]}\n"
        "falsification: {accel_bounds: *bounds}\n"
        "ppo: &ppo {n_steps: 64, batch_size: 64}\n"
        "evaluation: {<<: {every_steps: 0}, n_scenarios: 10}\n"
    )
    cfg = load_config(write(tmp_path, text))
    assert cfg.rarl.accel_bounds == cfg.falsification.accel_bounds == (-8.0, 2.0)
    assert cfg.evaluation.every_steps == 0


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("env:\n  kwargs: &a\n    x: *a\n", 3),
        ("env:\n  kwargs: &a [1, *a]\n", 2),
        ("a: &a {b: &b [*b]}\n", 1),
    ],
)
def test_recursive_anchor_is_refused(tmp_path, text, line):
    message = refused(write(tmp_path, text))
    assert f"cfg.yaml:{line}:" in message
    assert "recursive alias" in message


@pytest.mark.parametrize("depth", [3000, 5000])
@pytest.mark.parametrize("kind", ["list", "map"])
def test_deep_nesting_is_refused(tmp_path, depth, kind):
    inner = "[" * depth + "]" * depth if kind == "list" else "{a: " * depth + "1" + "}" * depth
    message = refused(write(tmp_path, f"env:\n  kwargs:\n    x: {inner}\n"))
    assert "cfg.yaml:3:" in message
    assert f"nested deeper than {MAX_YAML_DEPTH} levels" in message


def test_depth_limit_is_exact():
    assert parse_config_yaml("[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH)[0] is not None
    with pytest.raises(ConfigError, match="nested deeper"):
        parse_config_yaml("[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1))


@pytest.mark.parametrize(
    ("text", "where", "message"),
    [
        ("seed: 2020-02-30\n", ":1: ", "seed must be int, got '2020-02-30'"),
        ("seed: 2020-02-03\n", ":1: ", "seed must be int, got '2020-02-03'"),
        ("seed: !!float abc\n", ":1:7: ", "cannot read 'abc' as !!float"),
        ("seed: !!int 12ab\n", ":1:7: ", "cannot read '12ab' as !!int"),
        ("seed: !!int " + "9" * 5000 + "\n", ":1:7: ", "as !!int"),
        ("tensorboard: !!bool maybe\n", ":1:14: ", "cannot read 'maybe' as !!bool"),
        ("seed: !!timestamp 2020-02-30\n", ":1:7: ", "the tag !!timestamp is not allowed"),
        ("seed: !!binary aGVsbG8=\n", ":1:7: ", "the tag !!binary is not allowed"),
        ("seed: !!set {a, b}\n", ":1:7: ", "the tag !!set is not allowed"),
        ("seed: !!python/name:os.system\n", ":1:7: ", "!!python/name:os.system is not"),
        ("seed: !mine 3\n", ":1:7: ", "the tag !mine is not allowed"),
        ("? [a]\n: 1\n", ":1:3: ", "a key must be a string or a number"),
        ("method: ppo\n? {a: 1}\n: 1\n", ":2:3: ", "a key must be a string or a number"),
        ("seed: " + "9" * 400 + "\n", ":1: ", "seed must be in [0, 4294967295]"),
        ("seed: " + "9" * 400 + "\n", ":1: ", "got an integer of 400 digits"),
        ("method: ppo\n---\nmethod: rarl\n", ":2:1: ", "but found another document"),
    ],
)
def test_values_no_field_can_take_are_located(tmp_path, text, where, message):
    path = write(tmp_path, text)
    error = refused(path)
    assert error.startswith(f"{path}{where}")
    assert message in error
    assert len(error) < 500


# -- 2. sizes, types, strings --------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"ppo": {"hidden_sizes": [10**8, 10**8]}}, "ppo.hidden_sizes must be in [1, 4096]"),
        ({"ppo": {"hidden_sizes": [64] * (MAX_LAYERS + 1)}}, "has 17 layers; at most 16"),
        ({"ppo": {"n_steps": 10**10}}, "ppo.n_steps must be in [1, 4194304]"),
        ({"env": {"n_envs": 10**10}}, "env.n_envs must be in [1, 4096]"),
        ({"ppo": {"n_steps": 2**20}, "env": {"n_envs": 16}}, "steps per rollout; at most"),
        ({"env": {"n_trajectories": 1}}, "env.n_trajectories must be in [2, 1000000]"),
        ({"env": {"n_trajectories": 10**10}}, "env.n_trajectories must be in [2, 1000000]"),
        ({"falsification": {"control_points": 10**10}}, "control_points must be in [1, 501]"),
        ({"init_model": "x" * 10_000_000}, "init_model is 10,000,000 characters long"),
        ({"seed": 10**400}, "got an integer of 401 digits"),
        ({"seed": 10**5000}, "got an integer of many digits"),
        ({"seed": datetime.date(2020, 2, 3)}, "seed must be int, got datetime.date(2020, 2, 3)"),
        ({"total_steps": True}, "total_steps must be int, got True"),
    ],
)
def test_sizes_and_types_are_bounded(data, message):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, where="cfg.yaml")
    assert message in str(info.value)
    assert len(str(info.value)) < 500


def test_two_trajectories_are_enough():
    assert config_from_dict({"env": {"n_trajectories": 2}}).env.n_trajectories == 2


#: The fields checked: a car-following config has every field of the core's and its own.
RANGES = CarFollowingConfig.SCHEMA.ranges
PATH_STRINGS = CarFollowingConfig.SCHEMA.path_strings


def _fields(cls: type = CarFollowingConfig, prefix: str = "") -> list[tuple[str, typing.Any]]:
    """Every leaf field of the config as (dotted key, annotation)."""
    out = []
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        kind = hints[field.name]
        if dataclasses.is_dataclass(kind):
            out += _fields(kind, f"{prefix}{field.name}.")
        else:
            out.append((prefix + field.name, kind))
    return out


def _nested(key: str, value: typing.Any) -> dict:
    *sections, name = key.split(".")
    data: dict = {name: value}
    for section in reversed(sections):
        data = {section: data}
    return data


def _base(kind: typing.Any) -> typing.Any:
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if typing.get_origin(kind) in (typing.Union, __import__("types").UnionType):
        return _base(args[0])
    return typing.get_origin(kind) or kind


WRONG = {
    int: [True, 1.5, "1", datetime.date(2020, 1, 1), [1], {"a": 1}, b"1"],
    float: [True, "0.5", datetime.date(2020, 1, 1), [0.5], b"1"],
    str: [1, True, datetime.date(2020, 1, 1), b"x", ["a"], {"a": "b"}],
    bool: [1, 0, "yes", 1.0, [True]],
    tuple: ["x", 1, {"a": 1}, True],
    dict: [[1], "x", 1, True, b"x"],
}


@pytest.mark.parametrize(("key", "kind"), _fields(), ids=[k for k, _ in _fields()])
def test_every_field_refuses_every_wrong_type(key, kind):
    """A bool is not an int, a date is not an int, bytes are not a string, ..."""
    for value in WRONG[_base(kind)]:
        with pytest.raises(ConfigError, match=rf"^cfg\.yaml: {key}"):
            config_from_dict(_nested(key, value), where="cfg.yaml")


def key_is_tuple_of(kind: typing.Any, entry: type) -> bool:
    return typing.get_origin(kind) is tuple and typing.get_args(kind)[0] is entry


def _int_keys() -> list[str]:
    ints = [k for k, kind in _fields() if _base(kind) is int]
    return ints + [k for k, kind in _fields() if key_is_tuple_of(kind, int)]


@pytest.mark.parametrize("key", _int_keys())
def test_every_count_has_an_upper_bound_and_huge_ints_are_refused(key):
    bound = RANGES[key]
    assert bound.hi is not None, f"{key}: every int field needs an upper bound in RANGES"
    tuple_field = _base(dict(_fields())[key]) is tuple
    for value in (int(bound.hi) + 1, 10**400):
        with pytest.raises(ConfigError, match=rf"{key} must be in \[.*, got "):
            config_from_dict(_nested(key, [value] if tuple_field else value))


@pytest.mark.parametrize("key", [k for k, kind in _fields() if _base(kind) is float])
def test_an_int_past_the_float_range_is_refused(key):
    with pytest.raises(ConfigError, match=rf"{key} must be a finite float, got an integer of"):
        config_from_dict(_nested(key, 10**400))


def _string_keys() -> list[str]:
    return [k for k, kind in _fields() if _base(kind) is str or key_is_tuple_of(kind, str)]


@pytest.mark.parametrize("key", _string_keys())
def test_every_string_has_a_length_and_no_nul(key):
    limit = MAX_PATH_CHARS if key in PATH_STRINGS else MAX_NAME_CHARS
    tuple_field = key_is_tuple_of(dict(_fields())[key], str)
    for value, message in (("x" * (limit + 1), "characters long"), ("a\0b", "NUL character")):
        with pytest.raises(ConfigError, match=rf"^cfg\.yaml: {key} .*{message}"):
            config_from_dict(_nested(key, [value] if tuple_field else value), where="cfg.yaml")


@pytest.mark.parametrize("key", PATH_STRINGS)
def test_every_path_has_short_file_names(key):
    too_long = "dir/" + "n" * 256 + ".mtl"
    with pytest.raises(ConfigError, match=rf"^<config>: {key} has a file or folder name of 260 "):
        config_from_dict(_nested(key, too_long))
    assert config_from_dict({"init_model": "dir/" + "n" * 255}).init_model


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"max_torque": b"x"}, "env.kwargs.max_torque must be plain data"),
        ({"max_torque": {"a": [1, {"b": {1, 2}}]}}, "env.kwargs.max_torque.a[1].b must be plain"),
        ({"max_torque": list(range(200_000))}, "env.kwargs has more than 100,000 values"),
        ({1: 2}, "env.kwargs has the key 1: keyword names are identifiers"),
        ({"a b": 2}, "env.kwargs has the key 'a b'"),
    ],
)
def test_free_form_mappings_are_plain_data(kwargs, message):
    data = {"env": {"id": "frarl/Pendulum-v0", "kwargs": kwargs}}
    with pytest.raises(ConfigError, match="^<config>: " + message.replace("[", r"\[")):
        config_from_dict(data)


def test_a_cyclic_python_value_is_refused_not_recursed():
    cycle: list = []
    cycle.append(cycle)
    with pytest.raises(ConfigError, match="nests deeper than 64 levels"):
        config_from_dict({"env": {"id": "frarl/Pendulum-v0", "kwargs": {"max_torque": cycle}}})


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("~no_such_user_xyz/highd", "cannot be looked up: Could not determine home directory"),
        ("a" * 300, "has a file or folder name of 300 bytes; at most 255"),
        ("missing-folder", "is not a folder: looked for"),
    ],
)
def test_path_lookups_are_located(tmp_path, value, message):
    text = f"method: ppo\nenv:\n  scenarios: highd\n  highd_path: '{value}'\n"
    error = refused(write(tmp_path, text))
    assert error.startswith(f"{tmp_path / 'cfg.yaml'}:4: env.highd_path ")
    assert message in error


# -- 3. device, env.kwargs, empty configs, spec files --------------------------------------


@pytest.fixture
def cuda(monkeypatch):
    """Force what torch reports about CUDA and MPS (both sides are tested on every machine)."""
    import torch

    def force(cuda_devices: int, mps: bool = False) -> None:
        monkeypatch.setattr(torch.cuda, "is_available", lambda: cuda_devices > 0)
        monkeypatch.setattr(torch.cuda, "device_count", lambda: cuda_devices)
        monkeypatch.setattr(torch.backends.mps, "is_available", lambda: mps)

    return force


@pytest.mark.parametrize("device", ["cuda", "cuda:0", "mps"])
def test_a_missing_accelerator_is_refused(tmp_path, cuda, device):
    cuda(0)
    path = write(tmp_path, f"method: ppo\nppo:\n  device: {device}\n")
    message = refused(path)
    assert message.startswith(f"{path}:3: ppo.device is '{device}' but torch ")
    assert "use cpu" in message


def test_an_existing_accelerator_is_accepted(cuda):
    cuda(1, mps=True)
    for device in ("cuda", "cuda:0", "mps", "auto", "cpu"):
        assert config_from_dict({"ppo": {"device": device}}).ppo.device == device
    with pytest.raises(ConfigError, match=r"has 1 CUDA device\(s\), cuda:0 to cuda:0"):
        config_from_dict({"ppo": {"device": "cuda:1"}})


def test_auto_and_cpu_need_no_accelerator(cuda):
    cuda(0)
    assert config_from_dict({"ppo": {"device": "auto"}}).ppo.device == "auto"
    assert config_from_dict({"ppo": {"device": "cpu"}}).ppo.device == "cpu"


def test_car_following_env_kwargs_are_refused_with_the_env_keys(tmp_path):
    path = write(tmp_path, "method: ppo\nenv:\n  n_envs: 4\n  kwargs:\n    n_env: 8\n")
    message = refused(path)
    assert message.startswith(f"{path}:5: env.kwargs.n_env: a car-following run takes no ")
    assert "n_envs, scenarios, highd_path" in message
    assert message.endswith("did you mean 'n_envs'?")


def test_user_env_kwargs_are_checked_against_its_signature(tmp_path):
    text = "method: ppo\nenv:\n  id: frarl/Pendulum-v0\n  kwargs: {max_torq: 2.0}\n"
    message = refused(write(tmp_path, text))
    assert ":4: env.kwargs.max_torq: is not a keyword of frarl/Pendulum-v0 (it takes " in message
    assert "max_episode_steps" in message
    assert message.endswith("did you mean 'max_torque'?")
    good = "method: ppo\nenv:\n  id: frarl/Pendulum-v0\n  kwargs: {max_torque: 2.0}\n"
    assert load_config(write(tmp_path, good, "good.yaml")).env.kwargs == {"max_torque": 2.0}


PLANTED_ENV = """
import pathlib
import gymnasium
pathlib.Path({proof!r}).write_text("imported")

class PlantedEnv(gymnasium.Env):
    def __init__(self, strength=1.0):
        self.strength = strength

gymnasium.register(id="PlantedEnv-v0", entry_point=PlantedEnv)
"""


def test_module_env_kwargs_are_checked_when_made_never_at_load(tmp_path, monkeypatch):
    from frarl.training.world import user_vec_env

    proof = tmp_path / "imported"
    (tmp_path / "planted_env_mod.py").write_text(PLANTED_ENV.format(proof=str(proof)))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "planted_env_mod", raising=False)
    text = "method: ppo\nenv:\n  id: planted_env_mod:PlantedEnv-v0\n  kwargs: {strenght: 2}\n"
    cfg = load_config(write(tmp_path, text))
    assert not proof.exists(), "loading a config imported the env's module"
    with pytest.raises(ConfigError, match=r"^env\.kwargs\.strenght: is not a keyword of "):
        user_vec_env(cfg, seed=0)
    assert proof.exists()


@pytest.mark.parametrize("text", ["", "# only a comment\n", "{}\n", "---\n", "null\n", "~\n"])
def test_an_empty_config_is_refused(tmp_path, text):
    path = write(tmp_path, text)
    assert refused(path) == (
        f"{path}: the config is empty; state at least its method (method: ppo, rarl or frarl): "
        "every other key has a default, and an empty file would start a full 1,000,000-step run"
    )


def test_dev_null_and_dev_zero_are_refused():
    assert "the config is empty" in refused("/dev/null")
    assert "larger than 1,048,576 bytes" in refused("/dev/zero")


def test_a_huge_file_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    monkeypatch.setattr(ConfigLoader, "__init__", None)  # parsing would fail loudly
    path = write(tmp_path, "init_model: " + "x" * 10_000_000 + "\n")
    assert refused(path) == (
        f"{path}: the config is larger than 1,048,576 bytes "
        "(frarl.training.config_yaml.MAX_CONFIG_BYTES); is it a config file?"
    )


SECRET = "root-password-hunter2"


@pytest.mark.parametrize("name", ["passwd", "secret.txt", "secret.mtl.bak"])
def test_a_file_that_is_no_spec_is_never_echoed(tmp_path, name, capsys):
    (tmp_path / name).write_text(f"{SECRET}:x:0:0:root:/root:/bin/bash\n")
    path = write(tmp_path, f"method: frarl\nfalsification:\n  spec: {tmp_path / name}\n")
    message = refused(path)
    assert message.startswith(f"{path}:3: falsification.spec ")
    assert "does not end with .mtl" in message
    assert SECRET not in message
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    out = capsys.readouterr()
    assert SECRET not in out.err + out.out
    assert not (tmp_path / "run").exists()


def test_an_mtl_spec_is_accepted(tmp_path):
    (tmp_path / "mine.mtl").write_text("spec safety = G (gap > 0)\n")
    cfg = load_config(write(tmp_path, "method: frarl\nfalsification:\n  spec: mine.mtl\n"))
    assert cfg.falsification.spec == str(tmp_path / "mine.mtl")


# -- the CLI: exit 2 and one located line for each audit case ------------------------------


@pytest.mark.parametrize(
    "text",
    [
        bomb(),
        "env:\n  kwargs:\n" + bomb(indent="    "),
        "env:\n  kwargs: &a\n    x: *a\n",
        "env:\n  kwargs:\n    x: " + "[" * 4000 + "]" * 4000 + "\n",
        "seed: 2020-02-30\n",
        "seed: !!float abc\n",
        "? [a]\n: 1\n",
        "seed: " + "9" * 400 + "\n",
        "method: ppo\nppo:\n  n_steps: 10000000000\n",
        "method: ppo\nenv:\n  kwargs: {n_env: 4}\n",
        "",
    ],
    ids=[
        "bomb",
        "bomb-kwargs",
        "recursive",
        "deep",
        "date",
        "float-tag",
        "unhashable",
        "huge-seed",
        "huge-n-steps",
        "cf-kwargs",
        "empty",
    ],
)
def test_cli_exits_2_with_one_located_line(tmp_path, text, capsys):
    path = write(tmp_path, text)
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"frarl train: error: {path}")
    assert err.count("\n") == 1
    assert "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_plain_data_round_trips_through_the_safe_dump(tmp_path):
    """What the loader accepts, save_config writes and the loader reads back (no tags)."""
    from frarl.training.config import save_config

    cfg = config_from_dict({"env": {"id": "frarl/Pendulum-v0", "kwargs": {"max_torque": 2.0}}})
    save_config(cfg, tmp_path / "config.yaml")
    assert "!!" not in (tmp_path / "config.yaml").read_text()
    assert yaml.safe_load((tmp_path / "config.yaml").read_text())["env"]["kwargs"]
    assert load_config(tmp_path / "config.yaml") == cfg
