"""Experiment configuration: frozen dataclasses loaded from YAML with strict key checking.

A config file mirrors :class:`TrainConfig`: top-level run fields plus one section per concern
(``ppo``, ``env``, ``rarl``, ``falsification``, ``evaluation``, ``checkpoint``). Every field has
a default, so a file states only what differs. Files are read with ``yaml.safe_load``; unknown
keys and ill-typed values raise :class:`~mtlfalsify.errors.ConfigError` naming the file, the
dotted key and the closest valid key. The resolved config (defaults filled in) is written next
to the results so a run folder alone reproduces the run.

PPO hyper-parameters follow the paper's "Baseline Model" section (OpenAI Baselines defaults,
Adam lr 3e-4, GAE lambda 0.95, gamma 0.99, batch size 128, shared 64x64 tanh network). Baselines'
``ppo2`` knobs map onto SB3 as ``nsteps * nenvs = n_steps * n_envs`` (rollout size per
iteration), ``nminibatches = n_steps * n_envs / batch_size``, ``noptepochs = n_epochs``,
``lam = gae_lambda``, ``cliprange = clip_range``; ``ent_coef``, ``vf_coef``,
``max_grad_norm`` keep their names. The paper's "batch size 128" is SB3's minibatch
``batch_size``; the rollout is Baselines' default 2048 steps (16 envs x 128 steps).

>>> cfg = config_from_dict({"method": "frarl", "ppo": {"n_epochs": 10}})
>>> cfg.method, cfg.ppo.n_epochs, cfg.ppo.batch_size
('frarl', 10, 128)
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from mtlfalsify.errors import ConfigError, did_you_mean

METHODS = ("ppo", "rarl", "frarl")
SYSTEMS = ("ba", "acc")


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """SB3 PPO hyper-parameters (one field per constructor argument we set).

    Attributes:
        learning_rate: Adam step size (paper: 3e-4).
        n_steps: Steps per env per iteration; the rollout is ``n_steps * env.n_envs``.
        batch_size: Minibatch size of the PPO update (paper: 128).
        n_epochs: Passes over the rollout per iteration (Baselines ``noptepochs`` = 4).
        gamma: Discount factor (0.99).
        gae_lambda: GAE lambda of the paper's eq. (15) (0.95).
        clip_range: PPO clipping epsilon of eq. (16) (0.2).
        ent_coef: Entropy bonus (Baselines: 0).
        vf_coef: Value-loss weight c of eq. (16) (0.5).
        max_grad_norm: Gradient clipping norm (0.5).
        hidden_sizes: Hidden layer widths (64, 64).
        activation: ``tanh`` or ``relu``.
        shared_network: True: policy and value share the hidden layers (the paper's design,
            Baselines' ``value_network='shared'``); False: separate 64x64 trunks (SB3 default).
        log_std_init: Initial log standard deviation of the Gaussian policy.
        ortho_init: Orthogonal initialisation as in Baselines.
        normalize_advantage: Normalise advantages per minibatch (Baselines does).
        device: Torch device; ``cpu`` is fastest for 64x64 MLPs.
    """

    learning_rate: float = 3e-4
    n_steps: int = 128
    batch_size: int = 128
    n_epochs: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    shared_network: bool = True
    log_std_init: float = 0.0
    ortho_init: bool = True
    normalize_advantage: bool = True
    device: str = "cpu"


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The training environment (the native batched VecEnv).

    Attributes:
        n_envs: Vehicle pairs simulated in parallel.
        scenarios: Scenario source for the leader: ``synthetic`` (built-in generator) or
            ``highd`` (needs ``highd_path``).
        highd_path: Folder of a HighD copy, for ``scenarios: highd``.
        n_trajectories: Size of the synthetic data set (None: the library default, 93,454).
        data_seed: Seed of the synthetic generator and of the train/test split.
    """

    n_envs: int = 16
    scenarios: str = "synthetic"
    highd_path: str | None = None
    n_trajectories: int | None = None
    data_seed: int = 0


@dataclasses.dataclass(frozen=True)
class RARLConfig:
    """RARL (Pinto et al. 2017): a PPO adversary drives the leader's acceleration.

    Attributes:
        protagonist_iterations: N_mu, protagonist PPO iterations per round (paper: 10).
        adversary_iterations: N_nu, adversary PPO iterations per round (paper: 1).
        accel_bounds: The adversary's leader acceleration range in m/s^2 (same as the
            falsifier's input range).
    """

    protagonist_iterations: int = 10
    adversary_iterations: int = 1
    accel_bounds: tuple[float, float] = (-10.0, 3.0)


@dataclasses.dataclass(frozen=True)
class FalsificationConfig:
    """The FRARL adversary (Algorithm 1) and the ``frarl falsify`` command.

    Attributes:
        every_iterations: Falsify after every this many PPO iterations past the warm-up
            (paper: 10).
        n_scenarios: Falsifying scenarios to collect per round (paper: 10).
        method: Falsifier name in the mtlfalsify registry (``cross-entropy``, ``uniform``,
            ``montecarlo``).
        budget: Simulations per falsifier run.
        max_runs: Falsifier runs per round at most (each run stops at its first
            counterexample; runs continue with new seeds until ``n_scenarios`` are found).
        spec: Spec file; None selects ``specs/frarl/<system>.mtl``.
        spec_name: Spec inside the file (default ``safety``, eq. 9).
        control_points: Leader acceleration control points over the 20 s horizon (11: a
            knot every 2 s).
        interpolation: Control-point interpolation (``constant``, ``linear``, ``pchip``).
        accel_bounds: Leader acceleration range in m/s^2.
        gap_bounds: Range of the initial gap above the safe distance, m (paper: [0, 40]).
        velocity_bounds: Range of the leader's initial velocity, m/s.
        mixing_ratio: Probability that a training episode uses a falsified scenario instead of
            a dataset one. Default 1.0: the paper's Algorithm 1 replaces the environment by the
            falsified one (``E <- E(x0, u)``) and "the computed traces were randomly picked by
            the simulator".
        pool_size: Most recent falsified scenarios kept in the pool (10: each round replaces
            the previous one, as in Algorithm 1).
        seed: Base seed of the falsifier (round r uses ``seed + r``).
    """

    every_iterations: int = 10
    n_scenarios: int = 10
    method: str = "cross-entropy"
    budget: int = 500
    max_runs: int = 20
    spec: str | None = None
    spec_name: str = "safety"
    control_points: int = 11
    interpolation: str = "pchip"
    accel_bounds: tuple[float, float] = (-10.0, 3.0)
    gap_bounds: tuple[float, float] = (0.0, 40.0)
    velocity_bounds: tuple[float, float] = (10.0, 40.0)
    mixing_ratio: float = 1.0
    pool_size: int = 10
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class EvaluationConfig:
    """Learning-curve evaluation during training on fixed scenario subsets.

    Attributes:
        every_steps: Evaluate after every this many training steps (0 disables).
        n_scenarios: Size of the fixed subsets of the test split and of random scenarios.
        seed: Seed choosing the subsets (fixed for the whole run, so curves are comparable).
    """

    every_steps: int = 20_000
    n_scenarios: int = 1000
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class CheckpointConfig:
    """Checkpointing for resume.

    Attributes:
        every_steps: Save a checkpoint after every this many training steps (0: only at the end).
        keep: Checkpoints kept on disk (older ones are deleted).
    """

    every_steps: int = 50_000
    keep: int = 2


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A whole training run.

    Attributes:
        method: ``ppo``, ``rarl`` or ``frarl``.
        system: ``ba`` (braking assistance) or ``acc`` (adaptive cruise control).
        total_steps: Protagonist environment steps.
        warmup_steps: t_f of Algorithm 1: steps before any adversary acts (paper: 200,000);
            used by ``rarl`` and ``frarl``.
        seed: Seed of PPO, the environment and the adversaries.
        tensorboard: Also write TensorBoard event files (needs ``tensorboard``).
        ppo: PPO hyper-parameters (shared by protagonist and RARL adversary).
        env: Training environment.
        rarl: RARL adversary settings.
        falsification: FRARL adversary settings.
        evaluation: Learning-curve evaluation.
        checkpoint: Checkpointing.
    """

    method: str = "ppo"
    system: str = "ba"
    total_steps: int = 1_000_000
    warmup_steps: int = 200_000
    seed: int = 0
    tensorboard: bool = False
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    rarl: RARLConfig = dataclasses.field(default_factory=RARLConfig)
    falsification: FalsificationConfig = dataclasses.field(default_factory=FalsificationConfig)
    evaluation: EvaluationConfig = dataclasses.field(default_factory=EvaluationConfig)
    checkpoint: CheckpointConfig = dataclasses.field(default_factory=CheckpointConfig)

    @property
    def rollout_steps(self) -> int:
        """Environment steps per PPO iteration, ``n_steps * n_envs``."""
        return self.ppo.n_steps * self.env.n_envs

    @property
    def adversary_start_iteration(self) -> int:
        """The first PPO iteration boundary with ``t > t_f`` (Algorithm 1's "if t > t_f").

        At the boundary after iteration i, ``t = i * rollout_steps``; the adversary (FRARL's
        falsifier, RARL's agent) first acts at the smallest i with ``t > warmup_steps``.
        """
        return self.warmup_steps // self.rollout_steps + 1


def _check_values(cfg: TrainConfig, where: str) -> None:
    """Raise ConfigError for values that type-check but make no sense."""
    choices = {
        "method": (cfg.method, METHODS),
        "system": (cfg.system, SYSTEMS),
        "env.scenarios": (cfg.env.scenarios, ("synthetic", "highd")),
        "ppo.activation": (cfg.ppo.activation, ("tanh", "relu")),
        "falsification.interpolation": (
            cfg.falsification.interpolation,
            ("constant", "linear", "pchip"),
        ),
    }
    for key, (value, allowed) in choices.items():
        if value not in allowed:
            raise ConfigError(
                f"{where}: {key} is '{value}'{did_you_mean(value, allowed)} "
                f"(allowed: {', '.join(allowed)})"
            )
    positive = {
        "total_steps": cfg.total_steps,
        "ppo.n_steps": cfg.ppo.n_steps,
        "ppo.batch_size": cfg.ppo.batch_size,
        "ppo.n_epochs": cfg.ppo.n_epochs,
        "ppo.learning_rate": cfg.ppo.learning_rate,
        "env.n_envs": cfg.env.n_envs,
        "rarl.protagonist_iterations": cfg.rarl.protagonist_iterations,
        "rarl.adversary_iterations": cfg.rarl.adversary_iterations,
        "falsification.every_iterations": cfg.falsification.every_iterations,
        "falsification.n_scenarios": cfg.falsification.n_scenarios,
        "falsification.budget": cfg.falsification.budget,
        "falsification.max_runs": cfg.falsification.max_runs,
        "falsification.control_points": cfg.falsification.control_points,
        "falsification.pool_size": cfg.falsification.pool_size,
        "evaluation.n_scenarios": cfg.evaluation.n_scenarios,
        "checkpoint.keep": cfg.checkpoint.keep,
    }
    for key, value in positive.items():
        if value <= 0:
            raise ConfigError(f"{where}: {key} must be positive, got {value}")
    for key, value in {
        "warmup_steps": cfg.warmup_steps,
        "evaluation.every_steps": cfg.evaluation.every_steps,
        "checkpoint.every_steps": cfg.checkpoint.every_steps,
    }.items():
        if value < 0:
            raise ConfigError(f"{where}: {key} must be >= 0, got {value}")
    if not 0.0 <= cfg.falsification.mixing_ratio <= 1.0:
        raise ConfigError(
            f"{where}: falsification.mixing_ratio must be in [0, 1], "
            f"got {cfg.falsification.mixing_ratio}"
        )
    for key, (lo, hi) in {
        "rarl.accel_bounds": cfg.rarl.accel_bounds,
        "falsification.accel_bounds": cfg.falsification.accel_bounds,
        "falsification.gap_bounds": cfg.falsification.gap_bounds,
        "falsification.velocity_bounds": cfg.falsification.velocity_bounds,
    }.items():
        if not lo < hi:
            raise ConfigError(f"{where}: {key} needs lo < hi, got [{lo}, {hi}]")
    if cfg.env.scenarios == "highd" and cfg.env.highd_path is None:
        raise ConfigError(f"{where}: env.scenarios 'highd' needs env.highd_path")


_SCALAR_CHECKS = {
    bool: lambda v: isinstance(v, bool),
    int: lambda v: isinstance(v, int) and not isinstance(v, bool),
    float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    str: lambda v: isinstance(v, str),
}


def _convert(value: Any, annotation: Any, key: str, where: str) -> Any:
    """Check ``value`` against a field annotation and convert it (lists -> tuples, int -> float)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        inner = [a for a in options if a is not type(None)]
        return _convert(value, inner[0], key, where)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: {key} must be a mapping, got {value!r}")
        return _build(annotation, value, f"{key}.", where)
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: {key} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]", where) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: {key} must have {len(args)} entries, got {value!r}")
        return tuple(
            _convert(v, a, f"{key}[{i}]", where)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    # bool is an int subclass: reject True for int fields and 1 for bool fields explicitly.
    accepts = _SCALAR_CHECKS.get(annotation)
    if accepts is not None and accepts(value):
        return float(value) if annotation is float else value
    name = getattr(annotation, "__name__", str(annotation))
    raise ConfigError(f"{where}: {key} must be {name}, got {value!r}")


def _build(cls: type, data: Mapping[str, Any], prefix: str, where: str) -> Any:
    """Instantiate dataclass ``cls`` from ``data``, rejecting unknown keys with a suggestion."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in data.items():
        if key not in names:
            raise ConfigError(
                f"{where}: unknown key '{prefix}{key}'{did_you_mean(str(key), names)} "
                f"(valid keys{' in ' + prefix[:-1] if prefix else ''}: {', '.join(names)})"
            )
        values[key] = _convert(value, hints[key], prefix + key, where)
    return cls(**values)


def config_from_dict(data: Mapping[str, Any] | None, *, where: str = "<config>") -> TrainConfig:
    """Build and validate a :class:`TrainConfig` from a plain mapping (a parsed YAML file).

    Args:
        data: Nested mapping of config keys; None means all defaults.
        where: Name used in error messages (the file path).

    Raises:
        ConfigError: On unknown keys (with a suggestion), wrong types or invalid values.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{where}: the config must be a mapping of keys, got {type(data).__name__}"
        )
    cfg = _build(TrainConfig, data, "", where)
    _check_values(cfg, where)
    return cfg


def load_config(path: str | Path) -> TrainConfig:
    """Read a YAML config file (``yaml.safe_load``) into a validated :class:`TrainConfig`.

    Raises:
        ConfigError: If the file is missing, is not valid YAML, or has bad keys or values.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        loc = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        raise ConfigError(f"{path}{loc}: invalid YAML: {getattr(exc, 'problem', exc)}") from None
    return config_from_dict(data, where=str(path))


def config_to_dict(cfg: TrainConfig) -> dict[str, Any]:
    """Return the config as plain YAML-able data (tuples become lists)."""

    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value

    return plain(dataclasses.asdict(cfg))


def save_config(cfg: TrainConfig, path: str | Path) -> None:
    """Write the resolved config (every field, defaults included) as YAML."""
    Path(path).write_text(yaml.safe_dump(config_to_dict(cfg), sort_keys=False), encoding="utf-8")


def override(cfg: TrainConfig, **changes: Any) -> TrainConfig:
    """Return ``cfg`` with top-level fields (``seed``, ``total_steps``) replaced, revalidated."""
    new = dataclasses.replace(cfg, **{k: v for k, v in changes.items() if v is not None})
    _check_values(new, "<override>")
    return new
