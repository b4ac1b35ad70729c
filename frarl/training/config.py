"""Experiment configuration: frozen dataclasses loaded from YAML with strict key checking.

A config file mirrors :class:`TrainConfig`: top-level run fields plus one section per concern
(``ppo``, ``env``, ``rarl``, ``falsification``, ``evaluation``, ``checkpoint``). Every field has
a default, so a file states only what differs (but an empty file is refused: it would start a
full default run). Files are read with the bounded safe loader of
:mod:`frarl.training.config_yaml` (plain data, no alias bombs, located errors); unknown keys,
ill-typed values and values out of range (:data:`RANGES`, with upper bounds on every size)
raise :class:`~mtlfalsify.errors.ConfigError` naming the file, the line, the dotted key and the
closest valid key. The resolved config (defaults filled in) is written next to the results so
a run folder alone reproduces the run.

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
import re
import reprlib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from frarl.registration import STANDSTILL_MODES, SYSTEM_WORLDS
from frarl.training.config_ranges import (  # RANGES and the bounds: importable here too
    _FINITE,
    MAX_LAYERS,
    MAX_NAME_CHARS,
    MAX_PATH_CHARS,
    MAX_PATH_COMPONENT_BYTES,
    MAX_ROLLOUT_STEPS,
    PATH_STRINGS,
    RANGES,
    Range,  # noqa: F401
)
from frarl.training.config_yaml import (  # ConfigLoader: moved there, importable here too
    ConfigLoader,  # noqa: F401
    key_lines,
    parse_config_yaml,
    plain_problem,
    read_config_text,
    shorten,
)
from mtlfalsify.atomic import atomic_write_text
from mtlfalsify.errors import ConfigError, did_you_mean

METHODS = ("ppo", "rarl", "frarl")
#: The built-in systems a config may name (the car-following client, frarl.registration).
SYSTEMS = tuple(SYSTEM_WORLDS)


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
        log_std_final: Issue 12's log-std schedule (None: off, the paper): the Gaussian's
            log standard deviation is capped by a cap falling linearly from its value at the
            end of the warm-up to ``log_std_final`` at ``total_steps``, so the stochastic
            policy that trains converges on the deterministic one that is evaluated and
            falsified (:class:`frarl.training.schedules.LogStdSchedule`).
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
    log_std_final: float | None = None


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
        id: A user's scenario env instead of car following: a gymnasium id, ``module:Env-v0``
            imports ``module`` first (docs/frarl_library.md); ``n_envs`` copies train.
        kwargs: Keyword arguments of ``gymnasium.make(id, ...)``.
        safe_distance_weight: w of the dense safe-distance reward term
            ``w * (rho_t - rho_{t-1})`` of :mod:`frarl.car_following.envs.monitoring` (0: off, the
            paper).
        action_rate_weight: w of the smoothness term ``-w ((a_t - a_{t-1}) / 20)^2`` of
            :func:`frarl.car_following.envs.rewards.action_rate_term` (0: off, the paper).
        keep_up_bonus: b of the keep-up bonus ``+b`` on the steps eq. (14) rewards with 0
            (:func:`frarl.car_following.envs.rewards.keep_up_term`; 0: off, the paper).
        standstill: What braking at v_ego = 0 does (:attr:`frarl.car_following.envs.dynamics.
            CarFollowingParams.standstill`): ``reverse`` (the paper's point mass drives
            backwards) or ``hold`` (the brakes hold the ego at 0), in training, evaluation
            and falsification alike.
    """

    n_envs: int = 16
    scenarios: str = "synthetic"
    highd_path: str | None = None
    n_trajectories: int | None = None
    data_seed: int = 0
    id: str | None = None
    kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    safe_distance_weight: float = 0.0
    action_rate_weight: float = 0.0
    keep_up_bonus: float = 0.0
    standstill: str = "reverse"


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
        space: The search space of a user's env (``env.id``): ``initial: {name: [lo, hi]}``,
            ``inputs: {name: {bounds: [lo, hi], control_points: k, interpolation: pchip}}``,
            ``horizon``, ``dt`` (:meth:`mtlfalsify.SearchSpace.from_dict`); the
            car-following fields above are ignored then.
        spaces: Issue 12: the named search spaces the falsifier attacks in turn, round r
            using ``spaces[r % len(spaces)]`` (``train``: the fields above; ``rich``:
            :data:`frarl.car_following.training.envs.SPACES`).
        replay_worst: Issue 12's prioritised replay: the pool's this many lowest-robustness
            counterexamples are played twice as often (0: off, uniform as in Algorithm 1).
        perturbations: Issue 12: this many random perturbations of the worst counterexamples
            join the scenarios the envs play (0: off).
        perturbation_scale: Standard deviation of a perturbation, as a fraction of each
            search-space range (values are clipped to the range).
        options: Constructor options of ``method``'s falsifier (e.g. ``learning_rate`` of
            ``gradient``, docs/differentiable.md); None: its defaults. Used by training rounds
            and ``frarl falsify`` when it runs ``method`` (another ``--method``: defaults).
        certify_rounds: Issue 12's falsification certificate: training ends early once this
            many consecutive rounds found no counterexample within their whole budget
            (``max_runs`` x ``budget`` simulations each); 0: off (train ``total_steps``).
        certify_min_steps: The certificate ends a run only at a round at or after this many
            steps (0: at any round).
        methods: Issue 26's portfolio adversary, instead of ``method``: a list of falsifier
            names and mappings ``{name: cma, options: {...}}`` (:mod:`frarl.portfolio`); None:
            ``method`` alone. ``method`` then reads as the first one's name (so a resolved
            config states both; given with another name, it is refused), and ``options`` must
            stay unset (each entry carries its own).
        schedule: Which falsifiers of ``methods`` attack at each round: ``round-robin``,
            ``bandit`` or ``all`` (:mod:`frarl.portfolio`).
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
    space: dict[str, Any] | None = None
    options: dict[str, Any] | None = None
    spaces: tuple[str, ...] = ("train",)
    replay_worst: int = 0
    perturbations: int = 0
    perturbation_scale: float = 0.05
    certify_rounds: int = 0
    certify_min_steps: int = 0
    methods: tuple[Any, ...] | None = None
    schedule: str = "round-robin"

    def __post_init__(self) -> None:
        # ``method`` reads as the portfolio's first falsifier (what ``frarl falsify`` runs);
        # the name the config gave is kept to refuse ``method`` and ``methods`` both given.
        object.__setattr__(self, "_given_method", self.method)
        first = _first_method_name(self.methods)
        if first is not None and self.method == DEFAULT_METHOD:
            object.__setattr__(self, "method", first)

    def options_of(self, method: str) -> dict[str, Any] | None:
        """The options the config gives falsifier ``method`` (None: the falsifier's defaults).

        A portfolio (``methods``) gives each entry's own; otherwise ``options`` belong to
        ``method``.
        """
        if self.methods is None:
            return dict(self.options) if method == self.method and self.options else None
        for entry in self.methods:
            if isinstance(entry, Mapping) and entry.get("name") == method:
                return dict(entry.get("options") or {}) or None
        return None


#: The falsifier of ``falsification.method`` when the config names none.
DEFAULT_METHOD = "cross-entropy"


def _first_method_name(methods: tuple[Any, ...] | None) -> str | None:
    """The name of the first entry of ``falsification.methods`` (None if it has none)."""
    if not methods:
        return None
    first = methods[0]
    name = first.get("name") if isinstance(first, Mapping) else first
    return name if isinstance(name, str) else None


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
        init_model: Issue 12: start from this ``model.zip``'s weights (e.g. a finished FRARL
            run's policy, to fine-tune it) instead of a fresh network; None: fresh.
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
    init_model: str | None = None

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


#: Fields with a fixed set of values, by dotted key.
CHOICES: dict[str, tuple[str, ...]] = {
    "method": METHODS,
    "system": SYSTEMS,
    "env.scenarios": ("synthetic", "highd"),
    "env.standstill": STANDSTILL_MODES,
    "ppo.activation": ("tanh", "relu"),
    "falsification.interpolation": ("constant", "linear", "pchip"),
    "falsification.schedule": ("round-robin", "bandit", "all"),
}

#: Fields a user's env (``env.id``) needs, by method: car following has defaults for them.
USER_ENV_NEEDS: dict[str, tuple[str, ...]] = {
    "frarl": ("falsification.spec", "falsification.space"),
    "rarl": ("falsification.space",),
}

#: Ordered (lo, hi) pairs.
INTERVALS = (
    "rarl.accel_bounds",
    "falsification.accel_bounds",
    "falsification.gap_bounds",
    "falsification.velocity_bounds",
)

#: Tuple fields that need at least one entry.
NON_EMPTY = ("ppo.hidden_sizes", "falsification.spaces")

#: The named falsification search spaces (:data:`frarl.car_following.training.envs.SPACES`).
SEARCH_SPACES = ("train", "rich")

_DEVICE = re.compile(r"(cpu|cuda(:[0-9]+)?|mps|auto)\Z")

#: Free-form mapping fields: plain data (:func:`~frarl.training.config_yaml.plain_problem`),
#: checked where they are used; the first two are keyword arguments, so their keys are strings.
FREE_FORM = ("env.kwargs", "falsification.options", "falsification.space")
_KEYWORD_MAPPINGS = ("env.kwargs", "falsification.options")

#: The keys of ``env`` that set a car-following env (``env.kwargs`` is a user env's).
CAR_FOLLOWING_ENV_KEYS = ("n_envs", "scenarios", "highd_path", "n_trajectories", "data_seed",
                          "safe_distance_weight", "action_rate_weight", "keep_up_bonus",
                          "standstill")  # fmt: skip

#: What a spec file's name ends with: a spec error quotes the offending line of the file, so
#: ``falsification.spec: /etc/passwd`` would print a line of a file that is no spec.
SPEC_SUFFIX = ".mtl"

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlong = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def _show(value: Any) -> str:
    """A short repr of a config value for an error message (a 400-digit seed, a 10 MB path)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"an integer of {len(str(value)) if value.bit_length() < 10_000 else 'many'} digits"
    try:
        return shorten(_REPR.repr(value), 80)
    except Exception:  # e.g. a nested int past Python's str() digit limit
        return f"a {type(value).__name__}"


@dataclasses.dataclass(frozen=True)
class _Where:
    """Where config values come from, for error messages.

    Attributes:
        source: The file path (or ``<config>``, ``<override>``).
        lines: 1-based line of each dotted key in the file, when read from YAML.
        labels: How to name a key instead (``{"total_steps": "--steps"}`` for CLI flags).
    """

    source: str
    lines: Mapping[str, int] = dataclasses.field(default_factory=dict)
    labels: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def error(self, key: str, message: str, *, named: bool = True) -> ConfigError:
        """A ConfigError ``source[:line]: key message`` (without ``key`` unless ``named``).

        The line is the key's, or that of the nearest enclosing key the file states
        (``env.kwargs.a[2]`` is located at ``env.kwargs.a``).
        """
        line = self.line(key)
        place = f"{self.source}:{line}" if line is not None else self.source
        return ConfigError(f"{place}: {self.name(key) + ' ' if named else ''}{message}")

    def line(self, key: str) -> int | None:
        """The line of ``key``, or of its nearest enclosing key; None if the file has none."""
        while key:
            if key in self.lines:
                return self.lines[key]
            key = key[: max(key.rfind("."), key.rfind("["), 0)]
        return None

    def name(self, key: str) -> str:
        """The key as the user wrote it: a flag (``--steps``) or the dotted key."""
        return self.labels.get(key, key)


def _leaves(obj: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Every (dotted key, value) of the non-dataclass fields of a nested config."""
    out: list[tuple[str, Any]] = []
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if dataclasses.is_dataclass(value):
            out.extend(_leaves(value, f"{prefix}{field.name}."))
        else:
            out.append((prefix + field.name, value))
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def device_problem(device: str) -> str | None:
    """Why torch device ``device`` cannot train on this machine, or None if it can.

    ``cpu`` always can; ``auto`` is SB3's rule, ``cuda`` where torch sees a CUDA device, else
    ``cpu``. ``cuda``, ``cuda:N`` and ``mps`` must exist: SB3 would fall back to the CPU
    without a word (``cuda``) or torch fail once training starts (``mps``).
    """
    if device in ("cpu", "auto"):
        return None
    import torch

    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            return (
                "but torch sees no CUDA device on this machine, and SB3 would train on the CPU "
                "without a word: use cpu (the fastest for small MLPs) or auto (cuda where "
                "there is one, else cpu)"
            )
        index, count = int(device.partition(":")[2] or 0), torch.cuda.device_count()
        if index >= count:
            return f"but this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}"
    elif device == "mps" and not torch.backends.mps.is_available():
        return "but torch has no MPS device on this machine: use cpu or auto"
    return None


def _check_types(leaves: Mapping[str, Any], where: _Where) -> None:
    """Numbers in range, strings short and NUL-free, free-form mappings plain data."""
    for key, value in leaves.items():
        entries = value if isinstance(value, tuple) else (value,)
        bound = RANGES.get(key, _FINITE)
        limit = MAX_PATH_CHARS if key in PATH_STRINGS else MAX_NAME_CHARS
        for entry in entries:
            if _is_number(entry) and not bound.contains(entry):
                why = f" ({bound.why})" if bound.why else ""
                raise where.error(key, f"must be {bound.describe()}{why}, got {_show(entry)}")
            if isinstance(entry, str) and len(entry) > limit:
                raise where.error(
                    key, f"is {len(entry):,} characters long; at most {limit:,} are allowed"
                )
            if isinstance(entry, str) and "\0" in entry:
                raise where.error(key, f"contains a NUL character: {_show(entry)}")
            if isinstance(entry, str) and key in PATH_STRINGS:
                longest = max(len(part.encode(errors="replace")) for part in entry.split("/"))
                if longest > MAX_PATH_COMPONENT_BYTES:
                    raise where.error(
                        key,
                        f"has a file or folder name of {longest:,} bytes; at most "
                        f"{MAX_PATH_COMPONENT_BYTES} (frarl.training.config_ranges."
                        "MAX_PATH_COMPONENT_BYTES)",
                    )
    for key in FREE_FORM:
        value = leaves[key]
        if value is None:
            continue
        problem = plain_problem(value, max_string=MAX_PATH_CHARS)
        if problem is not None:
            raise where.error(key + problem[0], problem[1])
        if key in _KEYWORD_MAPPINGS:
            for name in value:
                if not isinstance(name, str) or not name.isidentifier():
                    raise where.error(
                        key, f"has the key {_show(name)}: keyword names are identifiers"
                    )


def _check_env_kwargs(env: EnvConfig, where: _Where) -> None:
    """``env.kwargs`` are refused for car following, and checked against ``env.id``'s make."""
    from frarl.training.env_kwargs import car_following_kwargs_problem, kwargs_problem

    if env.id is None:
        problem = car_following_kwargs_problem(env.kwargs, CAR_FOLLOWING_ENV_KEYS)
    else:
        problem = kwargs_problem(env.id, env.kwargs, import_modules=False)
    if problem is not None:
        key = f"env.kwargs.{problem[0]}"
        raise where.error(key, f"{where.name(key)}: {problem[1]}", named=False)


def _check_values(cfg: TrainConfig, where: _Where) -> None:
    """Raise ConfigError for values that type-check but make no sense (table-driven)."""
    leaves = dict(_leaves(cfg))
    _check_types(leaves, where)
    for key, allowed in CHOICES.items():
        value = leaves[key]
        if value not in allowed:
            raise where.error(
                key,
                f"is {_show(value)}{did_you_mean(value, allowed)} (allowed: {', '.join(allowed)})",
            )
    if not _DEVICE.match(cfg.ppo.device):
        raise where.error(
            "ppo.device",
            f"is {_show(cfg.ppo.device)}: not a torch device (cpu, cuda, cuda:N, mps, auto)",
        )
    problem = device_problem(cfg.ppo.device)
    if problem is not None:
        raise where.error("ppo.device", f"is '{cfg.ppo.device}' {problem}")
    for name in cfg.falsification.spaces:
        if name not in SEARCH_SPACES:
            raise where.error(
                "falsification.spaces",
                f"has {_show(name)}{did_you_mean(name, SEARCH_SPACES)} "
                f"(allowed: {', '.join(SEARCH_SPACES)})",
            )
    for key in NON_EMPTY:
        if not leaves[key]:
            raise where.error(key, "needs at least one entry")
    if len(cfg.ppo.hidden_sizes) > MAX_LAYERS:
        raise where.error(
            "ppo.hidden_sizes",
            f"has {len(cfg.ppo.hidden_sizes)} layers; at most {MAX_LAYERS} "
            "(frarl.training.config_ranges.MAX_LAYERS)",
        )
    if cfg.rollout_steps > MAX_ROLLOUT_STEPS:
        raise where.error(
            "ppo.n_steps",
            f"x env.n_envs = {cfg.ppo.n_steps} x {cfg.env.n_envs} = {cfg.rollout_steps:,} "
            f"steps per rollout; at most {MAX_ROLLOUT_STEPS:,} "
            "(frarl.training.config_ranges.MAX_ROLLOUT_STEPS)",
        )
    for key in INTERVALS:
        lo, hi = leaves[key]
        if not lo < hi:
            raise where.error(key, f"needs lo < hi, got [{lo}, {hi}]")
    if cfg.env.scenarios == "highd" and cfg.env.highd_path is None:
        raise where.error("env.scenarios", "'highd' needs env.highd_path")
    if cfg.env.id is not None:
        for key in USER_ENV_NEEDS.get(cfg.method, ()):
            if leaves[key] is None:
                raise where.error(key, f"is needed for method {cfg.method} on env.id {cfg.env.id}")
    _check_env_kwargs(cfg.env, where)
    spec = cfg.falsification.spec
    if spec is not None and not spec.endswith(SPEC_SUFFIX):
        raise where.error(
            "falsification.spec",
            f"{_show(spec)} does not end with {SPEC_SUFFIX}: it must name a spec file "
            "(specs/frarl/ba.mtl)",
        )
    _check_falsifier(cfg.falsification, where)
    _check_space(cfg.falsification.space, where)
    if cfg.method in ("rarl", "frarl") and cfg.total_steps <= cfg.warmup_steps:
        raise where.error(
            "total_steps",
            f"({cfg.total_steps}) must exceed warmup_steps ({cfg.warmup_steps}) for method "
            f"{cfg.method}: the adversary acts only after the warm-up, so the run would be "
            "plain PPO",
        )


def _check_space(space: Mapping[str, Any] | None, where: _Where) -> None:
    """``falsification.space`` builds a search space, checked at the line of the bad key.

    Built when the config loads (:meth:`mtlfalsify.SearchSpace.from_dict`), so a typo'd or
    oversized space is not found when training starts.
    """
    if space is None:
        return
    from mtlfalsify.falsify.space import SearchSpace

    key = "falsification.space"
    try:
        SearchSpace.from_dict(space, key)
    except ConfigError as exc:
        located, _, message = str(exc).partition(" ")  # "key: message" or "key must ..."
        raise where.error(located.removesuffix(":"), message) from None


def _check_falsifier(falsification: FalsificationConfig, where: _Where) -> None:
    """``falsification.method`` names a registered falsifier and ``options`` are its own.

    Checked when the config loads, at the key's line, rather than when training starts.
    """
    from mtlfalsify.errors import UnknownNameError
    from mtlfalsify.falsify.registry import get_falsifier, make_falsifier

    if falsification.methods is not None:
        _check_methods(falsification, where)
        return
    try:
        get_falsifier(falsification.method)
    except UnknownNameError as error:
        key = "falsification.method"
        raise where.error(key, f"{where.name(key)}: {error}", named=False) from None
    try:
        make_falsifier(falsification.method, falsification.options)
    except ConfigError as error:
        key = "falsification.options"
        raise where.error(key, f"{where.name(key)}: {error}", named=False) from None


def _check_methods(falsification: FalsificationConfig, where: _Where) -> None:
    """``falsification.methods``: a non-empty portfolio of registered falsifiers and options.

    Each entry a name or ``{name, options}`` (:func:`frarl.portfolio.members`, with a
    did-you-mean for a typo), each falsifier's options its own; ``method`` (other than the
    first entry's name) and ``options`` may not be given with it.
    """
    from frarl.portfolio import members
    from mtlfalsify.falsify.registry import make_falsifier

    key = "falsification.methods"
    methods = falsification.methods
    assert methods is not None
    if not methods:
        raise where.error(key, "is an empty list: give at least one falsifier (or use method)")
    given = getattr(falsification, "_given_method", falsification.method)
    stated = "falsification.method" in where.lines if where.lines else given != DEFAULT_METHOD
    if stated and given != _first_method_name(methods):
        raise where.error(
            key,
            f"and falsification.method ({_show(given)}) are both given: give method for one "
            "falsifier or methods for a portfolio, not both",
        )
    if falsification.options is not None:
        raise where.error(
            "falsification.options",
            "applies to falsification.method alone: with methods, give each falsifier its own "
            "(methods: [{name: cma, options: {...}}])",
        )
    for index, entry in enumerate(methods):
        problem = plain_problem(entry, max_string=MAX_NAME_CHARS)
        if problem is not None:
            raise where.error(f"{key}[{index}]{problem[0]}", problem[1])
    try:
        portfolio = members(list(methods))
        for index, member in enumerate(portfolio):
            try:
                make_falsifier(member.name, member.options)
            except ConfigError as error:
                raise ConfigError(f"method[{index}].options: {error}") from None
    except ConfigError as error:
        message = str(error).removeprefix("method")
        raise where.error(key, f"{where.name(key)}{message}", named=False) from None


_SCALAR_CHECKS = {
    bool: lambda v: isinstance(v, bool),
    int: lambda v: isinstance(v, int) and not isinstance(v, bool),
    float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    str: lambda v: isinstance(v, str),
}


def _convert(value: Any, annotation: Any, key: str, where: _Where) -> Any:
    """Check ``value`` against a field annotation and convert it (lists -> tuples, int -> float)."""
    if annotation is Any:  # a free-form entry (falsification.methods): checked where used
        return value
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        inner = [a for a in options if a is not type(None)]
        return _convert(value, inner[0], key, where)
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, Mapping):
            raise where.error(key, f"must be a mapping, got {_show(value)}")
        return _build(annotation, value, f"{key}.", where)
    if origin is dict:  # free-form mappings (env kwargs, a search space): checked where used
        if not isinstance(value, Mapping):
            raise where.error(key, f"must be a mapping, got {_show(value)}")
        return dict(value)
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, (list, tuple)):
            raise where.error(key, f"must be a list, got {_show(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_entry(v, args[0], key, i, where) for i, v in enumerate(value))
        if len(value) != len(args):
            raise where.error(key, f"must have {len(args)} entries, got {_show(value)}")
        return tuple(
            _entry(v, a, key, i, where) for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    # bool is an int subclass: reject True for int fields and 1 for bool fields explicitly.
    accepts = _SCALAR_CHECKS.get(annotation)
    if accepts is not None and accepts(value):
        if annotation is not float:
            return value
        try:
            return float(value)
        except OverflowError:  # an int past 1.8e308
            raise where.error(key, f"must be a finite float, got {_show(value)}") from None
    name = getattr(annotation, "__name__", str(annotation))
    raise where.error(key, f"must be {name}, got {_show(value)}")


def _entry(value: Any, annotation: Any, key: str, index: int, where: _Where) -> Any:
    """Convert entry ``index`` of tuple field ``key`` (errors name ``key[index]``)."""
    try:
        return _convert(value, annotation, key, where)
    except ConfigError:
        name = getattr(annotation, "__name__", str(annotation))
        raise where.error(key, f"[{index}] must be {name}, got {_show(value)}") from None


def _build(cls: type, data: Mapping[str, Any], prefix: str, where: _Where) -> Any:
    """Instantiate dataclass ``cls`` from ``data``, rejecting unknown keys with a suggestion."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in data.items():
        if key not in names:
            shown = shorten(str(key))
            raise where.error(
                prefix + str(key),
                f"unknown key '{prefix}{shown}'{did_you_mean(str(key), names)} "
                f"(valid keys{' in ' + prefix[:-1] if prefix else ''}: {', '.join(names)})",
                named=False,
            )
        values[key] = _convert(value, hints[key], prefix + key, where)
    return cls(**values)


def config_from_dict(
    data: Mapping[str, Any] | None,
    *,
    where: str = "<config>",
    lines: Mapping[str, int] | None = None,
) -> TrainConfig:
    """Build and validate a :class:`TrainConfig` from a plain mapping (a parsed YAML file).

    Args:
        data: Nested mapping of config keys; None means all defaults.
        where: Name used in error messages (the file path).
        lines: Line of each dotted key in the file, to locate errors (``file:line: ...``).

    Raises:
        ConfigError: On unknown keys (with a suggestion), wrong types or invalid values.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{where}: the config must be a mapping of keys, got {type(data).__name__}"
        )
    place = _Where(where, lines or {})
    cfg = _build(TrainConfig, data, "", place)
    _check_values(cfg, place)
    return cfg


def load_config(path: str | Path) -> TrainConfig:
    """Read a YAML config file into a validated :class:`TrainConfig`.

    The file is read with :class:`~frarl.training.config_yaml.ConfigLoader` (plain data, no
    duplicate keys, YAML 1.2 floats, bounded in bytes, depth and alias-expanded nodes); errors
    name the file and, where the key is known, its line. Relative file paths in it
    (:data:`PATH_KEYS`) are read from the file's folder (:func:`resolve_paths`).

    Raises:
        ConfigError: If the file is missing, too large, not UTF-8 or valid YAML, empty, or has
            bad keys or values, or a file it names does not exist.
    """
    path = Path(path)
    data, node = parse_config_yaml(read_config_text(path), str(path))
    if data is None or (isinstance(data, Mapping) and not data):
        raise ConfigError(
            f"{path}: the config is empty; state at least its method (method: ppo, rarl or "
            "frarl): every other key has a default, and an empty file would start a full "
            f"{TrainConfig.total_steps:,}-step run"
        )
    lines = key_lines(node)
    cfg = config_from_dict(data, where=str(path), lines=lines)
    return resolve_paths(cfg, path.parent, where=_Where(str(path), lines))


#: Config keys that name a file or a folder (what each must be). A relative path is read from
#: the folder of the config file that holds it, never from the working directory.
PATH_KEYS: dict[str, str] = {"falsification.spec": "file", "env.highd_path": "folder"}


def resolve_paths(
    cfg: TrainConfig, folder: str | Path, *, where: _Where | None = None
) -> TrainConfig:
    """``cfg`` with every path of :data:`PATH_KEYS` absolute, relative ones read from ``folder``.

    The absolute paths are what a run folder's ``config.yaml`` records, so ``frarl evaluate``,
    ``falsify`` and ``train --resume`` find the files from any working directory.

    Raises:
        ConfigError: Naming the key (and its line), if the file or folder does not exist.
    """
    where = where or _Where(str(folder))
    base = Path(folder).absolute()
    sections: dict[str, dict[str, str]] = {}
    for key, kind in PATH_KEYS.items():
        section, name = key.split(".")
        value = getattr(getattr(cfg, section), name)
        if value is None:
            continue
        try:
            path = base / Path(value).expanduser()  # an absolute value stays as it is
            found = path.is_file() if kind == "file" else path.is_dir()
        except (OSError, RuntimeError, ValueError) as exc:  # ~nobody, a too-long name, a NUL
            raise where.error(
                key, f"{_show(value)} cannot be looked up: {shorten(str(exc), 200)}"
            ) from None
        if not found:
            raise where.error(
                key,
                f"{_show(value)} is not a {kind}: looked for {shorten(str(path), 200)} (a "
                "relative path is read from the folder of the config file)",
            )
        sections.setdefault(section, {})[name] = str(path)
    return dataclasses.replace(
        cfg, **{s: dataclasses.replace(getattr(cfg, s), **c) for s, c in sections.items()}
    )


def run_label(cfg: TrainConfig) -> str:
    """What a run trains on, as status files, progress bars and reports name it.

    The scenario env's ``env.id``, else the built-in ``system``.
    """
    return cfg.env.id or cfg.system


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
    """Write the resolved config (every field, defaults included) as YAML, atomically.

    Raises:
        WriteError: The folder cannot be written (full disk, read-only), with the path.
    """
    atomic_write_text(path, yaml.safe_dump(config_to_dict(cfg), sort_keys=False), overwrite=True)


def override(
    cfg: TrainConfig,
    *,
    where: str = "<override>",
    labels: Mapping[str, str] | None = None,
    **changes: Any,
) -> TrainConfig:
    """Return ``cfg`` with top-level fields (``seed``, ``total_steps``) replaced, revalidated.

    Args:
        cfg: The config to change.
        where: Where the changes come from, for error messages (``command line``).
        labels: How errors name each changed field, e.g. ``{"total_steps": "--steps"}`` for
            the command-line flag that set it.
        **changes: New values; None leaves a field as it is.

    Raises:
        ConfigError: If a new value is invalid (named by its label).
    """
    new = dataclasses.replace(cfg, **{k: v for k, v in changes.items() if v is not None})
    _check_values(new, _Where(where, {}, labels or {}))
    return new
