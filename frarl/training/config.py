"""Experiment configuration: frozen dataclasses loaded from YAML with strict key checking.

A config file mirrors :class:`TrainConfig`: top-level run fields plus one section per concern
(``ppo``, ``env``, ``rarl``, ``falsification``, ``evaluation``, ``checkpoint``). Every field has
a default, so a file states only what differs (but an empty file is refused: it would start a
full default run). The classes here are the core's, those of a run on a scenario env
(``env.id``); a built-in system's client declares subclasses with its own fields and checks
(:class:`Schema`, :meth:`TrainConfig.check`), and :func:`config_class` picks the class from the
file's ``env.id`` / ``system`` (:data:`frarl.registration.SYSTEM_CONFIGS`, car following's
:mod:`frarl.car_following.training.config`), so the core names none of a client's keys.
Files are read with the bounded safe loader of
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

>>> cfg = config_from_dict({"env": {"id": "frarl/Pendulum-v0"}, "ppo": {"n_epochs": 10}})
>>> type(cfg).__name__, cfg.ppo.n_epochs, cfg.ppo.batch_size
('TrainConfig', 10, 128)
"""

from __future__ import annotations

import dataclasses
import re
import reprlib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import yaml

from frarl.registration import DEFAULT_SYSTEM, SYSTEM_WORLDS, system_config
from frarl.training.config_ranges import (  # RANGES and the bounds: importable here too
    FINITE,
    MAX_LAYERS,
    MAX_NAME_CHARS,
    MAX_PATH_CHARS,
    MAX_PATH_COMPONENT_BYTES,
    MAX_ROLLOUT_STEPS,
    PATH_STRINGS,
    RANGES,
    Range,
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
#: The built-in systems a config may name (the clients' worlds, frarl.registration).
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
    """The training environment: ``n_envs`` copies of a gymnasium scenario env.

    Attributes:
        n_envs: Envs simulated in parallel.
        id: The scenario env: a gymnasium id, ``module:Env-v0`` imports ``module`` first
            (docs/frarl_library.md); None on a built-in system's config (``system``).
        kwargs: Keyword arguments of ``gymnasium.make(id, ...)``.
    """

    n_envs: int = 16
    id: str | None = None
    kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class RARLConfig:
    """RARL (Pinto et al. 2017): a PPO adversary drives the env's inputs.

    Attributes:
        protagonist_iterations: N_mu, protagonist PPO iterations per round (paper: 10).
        adversary_iterations: N_nu, adversary PPO iterations per round (paper: 1).
    """

    protagonist_iterations: int = 10
    adversary_iterations: int = 1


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
        spec: Spec file (needed on a scenario env for ``frarl``; a built-in system has its
            own default).
        spec_name: Spec inside the file (default ``safety``, eq. 9).
        mixing_ratio: Probability that a training episode uses a falsified scenario instead of
            a dataset one. Default 1.0: the paper's Algorithm 1 replaces the environment by the
            falsified one (``E <- E(x0, u)``) and "the computed traces were randomly picked by
            the simulator".
        pool_size: Most recent falsified scenarios kept in the pool (10: each round replaces
            the previous one, as in Algorithm 1).
        seed: Base seed of the falsifier (round r uses ``seed + r``).
        space: The search space of a scenario env (``env.id``): ``initial: {name: [lo, hi]}``,
            ``inputs: {name: {bounds: [lo, hi], control_points: k, interpolation: pchip}}``,
            ``horizon``, ``dt`` (:meth:`mtlfalsify.SearchSpace.from_dict`).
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
    mixing_ratio: float = 1.0
    pool_size: int = 10
    seed: int = 0
    space: dict[str, Any] | None = None
    options: dict[str, Any] | None = None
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


#: Fields with a fixed set of values, by dotted key (the core's; a client adds its own).
CHOICES: dict[str, tuple[str, ...]] = {
    "method": METHODS,
    "ppo.activation": ("tanh", "relu"),
    "falsification.schedule": ("round-robin", "bandit", "all"),
}

#: String fields that name a file or folder, and which (``file`` or ``folder``): a relative
#: path is read from the folder of the config file that holds it, never from the working
#: directory.
PATH_KEYS: dict[str, str] = {"falsification.spec": "file"}


@dataclasses.dataclass(frozen=True)
class Schema:
    """What a config class's values must be beyond their types, as tables.

    :func:`config_from_dict` checks every field of a config against its class's
    ``SCHEMA``; a client's config class extends the core's (:meth:`extend`) with the keys it
    adds, so the core's tables name none of them.

    Attributes:
        choices: Fields with a fixed set of values, by dotted key.
        ranges: The :class:`~frarl.training.config_ranges.Range` of every numeric field (a
            test checks each int/float field of each config class has one).
        path_strings: String fields that name a file or folder (at most
            :data:`~frarl.training.config_ranges.MAX_PATH_CHARS` characters).
        path_keys: Those of them read from the config file's folder when relative
            (:func:`resolve_paths`), each a ``file`` or a ``folder``.
        intervals: Fields that are ordered ``(lo, hi)`` pairs, ``lo < hi``.
        non_empty: Tuple fields that need at least one entry.
    """

    choices: Mapping[str, tuple[str, ...]]
    ranges: Mapping[str, Range]
    path_strings: tuple[str, ...]
    path_keys: Mapping[str, str]
    intervals: tuple[str, ...] = ()
    non_empty: tuple[str, ...] = ()

    def extend(
        self,
        *,
        choices: Mapping[str, tuple[str, ...]] | None = None,
        ranges: Mapping[str, Range] | None = None,
        path_keys: Mapping[str, str] | None = None,
        path_strings: tuple[str, ...] = (),
        intervals: tuple[str, ...] = (),
        non_empty: tuple[str, ...] = (),
    ) -> Schema:
        """This schema with more entries (a subclass's fields), the tables merged."""
        return Schema(
            choices={**self.choices, **(choices or {})},
            ranges={**self.ranges, **(ranges or {})},
            path_strings=self.path_strings + path_strings,
            path_keys={**self.path_keys, **(path_keys or {})},
            intervals=self.intervals + intervals,
            non_empty=self.non_empty + non_empty,
        )


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A whole training run: on a scenario env (``env.id``), the core's config.

    A built-in system's client subclasses it (and its sections) with the fields of its
    system; :func:`config_class` picks the class a mapping loads as.

    Attributes:
        method: ``ppo``, ``rarl`` or ``frarl``.
        system: The built-in system the run is on (:data:`frarl.registration.SYSTEM_WORLDS`,
            a client's config class sets it); None: the scenario env ``env.id``.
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

    #: The checks of the values (a client's class extends it with its keys).
    SCHEMA: ClassVar[Schema] = Schema(
        choices=CHOICES, ranges=RANGES, path_strings=PATH_STRINGS, path_keys=PATH_KEYS,
        non_empty=("ppo.hidden_sizes",),
    )  # fmt: skip

    method: str = "ppo"
    system: str | None = None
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

    def check(self, where: Where) -> None:
        """Raise for values the :attr:`SCHEMA` tables cannot state (a subclass adds its own).

        The core's: a run is on a scenario env or a built-in system, not both, nor neither;
        a scenario env has what its method needs (:data:`USER_ENV_NEEDS`) and
        ``env.kwargs`` its entry point takes (:mod:`frarl.training.env_kwargs`).

        Raises:
            ConfigError: Located at the key by ``where``.
        """
        if self.system is not None and self.system not in SYSTEMS:
            raise where.error(
                "system",
                f"is {show_value(self.system)}{did_you_mean(self.system, SYSTEMS)} "
                f"(allowed: {', '.join(SYSTEMS)}, or a scenario env via env.id)",
            )
        if self.env.id is None:
            if self.system is None:
                raise where.error(
                    "env.id",
                    "is not given, nor a system: a run is on a scenario env (env.id) or a "
                    f"built-in system (system: {', '.join(SYSTEMS)})",
                )
            if type(self) is TrainConfig:  # built in Python: the client's keys are missing
                raise where.error(
                    "system",
                    f"is {show_value(self.system)}, whose runs have the client's config class "
                    "(frarl.registration.SYSTEM_CONFIGS): build it with config_from_dict",
                )
            return
        if self.system is not None:
            raise where.error(
                "system",
                f"({show_value(self.system)}) and env.id ({show_value(self.env.id)}) are both "
                "given: a run is on a scenario env (env.id) or a built-in system (system), not "
                "both",
            )
        leaves = dict(_leaves(self))
        for key in USER_ENV_NEEDS.get(self.method, ()):
            if leaves[key] is None:
                raise where.error(
                    key, f"is needed for method {self.method} on env.id {self.env.id}"
                )
        from frarl.training.env_kwargs import kwargs_problem

        problem = kwargs_problem(self.env.id, self.env.kwargs, import_modules=False)
        if problem is not None:
            key = f"env.kwargs.{problem[0]}"
            raise where.error(key, f"{where.name(key)}: {problem[1]}", named=False)


#: Fields a scenario env (``env.id``) needs, by method (a built-in system has defaults).
USER_ENV_NEEDS: dict[str, tuple[str, ...]] = {
    "frarl": ("falsification.spec", "falsification.space"),
    "rarl": ("falsification.space",),
}

_DEVICE = re.compile(r"(cpu|cuda(:[0-9]+)?|mps|auto)\Z")

#: Free-form mapping fields: plain data (:func:`~frarl.training.config_yaml.plain_problem`),
#: checked where they are used; the first two are keyword arguments, so their keys are strings.
FREE_FORM = ("env.kwargs", "falsification.options", "falsification.space")
_KEYWORD_MAPPINGS = ("env.kwargs", "falsification.options")

#: What a spec file's name ends with: a spec error quotes the offending line of the file, so
#: ``falsification.spec: /etc/passwd`` would print a line of a file that is no spec.
SPEC_SUFFIX = ".mtl"

_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlong = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def show_value(value: Any) -> str:
    """A short repr of a config value for an error message (a 400-digit seed, a 10 MB path)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"an integer of {len(str(value)) if value.bit_length() < 10_000 else 'many'} digits"
    try:
        return shorten(_REPR.repr(value), 80)
    except Exception:  # e.g. a nested int past Python's str() digit limit
        return f"a {type(value).__name__}"


@dataclasses.dataclass(frozen=True)
class Where:
    """Where config values come from, for error messages (:meth:`TrainConfig.check`'s).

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


def _check_types(leaves: Mapping[str, Any], schema: Schema, where: Where) -> None:
    """Numbers in range, strings short and NUL-free, free-form mappings plain data."""
    for key, value in leaves.items():
        entries = value if isinstance(value, tuple) else (value,)
        bound = schema.ranges.get(key, FINITE)
        limit = MAX_PATH_CHARS if key in schema.path_strings else MAX_NAME_CHARS
        for entry in entries:
            if _is_number(entry) and not bound.contains(entry):
                why = f" ({bound.why})" if bound.why else ""
                raise where.error(key, f"must be {bound.describe()}{why}, got {show_value(entry)}")
            if isinstance(entry, str) and len(entry) > limit:
                raise where.error(
                    key, f"is {len(entry):,} characters long; at most {limit:,} are allowed"
                )
            if isinstance(entry, str) and "\0" in entry:
                raise where.error(key, f"contains a NUL character: {show_value(entry)}")
            if isinstance(entry, str) and key in schema.path_strings:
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
                        key, f"has the key {show_value(name)}: keyword names are identifiers"
                    )


def _check_values(cfg: TrainConfig, where: Where) -> None:
    """Raise ConfigError for values that type-check but make no sense.

    Table-driven by the config class's :class:`Schema`, then its :meth:`TrainConfig.check`.
    """
    schema = type(cfg).SCHEMA
    leaves = dict(_leaves(cfg))
    _check_types(leaves, schema, where)
    for key, allowed in schema.choices.items():
        value = leaves[key]
        if value not in allowed:
            raise where.error(
                key,
                f"is {show_value(value)}{did_you_mean(value, allowed)} "
                f"(allowed: {', '.join(allowed)})",
            )
    if not _DEVICE.match(cfg.ppo.device):
        raise where.error(
            "ppo.device",
            f"is {show_value(cfg.ppo.device)}: not a torch device (cpu, cuda, cuda:N, mps, auto)",
        )
    problem = device_problem(cfg.ppo.device)
    if problem is not None:
        raise where.error("ppo.device", f"is '{cfg.ppo.device}' {problem}")
    for key in schema.non_empty:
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
    for key in schema.intervals:
        lo, hi = leaves[key]
        if not lo < hi:
            raise where.error(key, f"needs lo < hi, got [{lo}, {hi}]")
    cfg.check(where)
    spec = cfg.falsification.spec
    if spec is not None and not spec.endswith(SPEC_SUFFIX):
        raise where.error(
            "falsification.spec",
            f"{show_value(spec)} does not end with {SPEC_SUFFIX}: it must name a spec file "
            "(frarl/examples/pendulum.mtl)",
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


def _check_space(space: Mapping[str, Any] | None, where: Where) -> None:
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


def _check_falsifier(falsification: FalsificationConfig, where: Where) -> None:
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


def _check_methods(falsification: FalsificationConfig, where: Where) -> None:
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
            f"and falsification.method ({show_value(given)}) are both given: give method for one "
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


def _convert(value: Any, annotation: Any, key: str, where: Where) -> Any:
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
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        if not isinstance(value, Mapping):
            raise where.error(key, f"must be a mapping, got {show_value(value)}")
        return _build(annotation, value, f"{key}.", where)
    if origin is dict:  # free-form mappings (env kwargs, a search space): checked where used
        if not isinstance(value, Mapping):
            raise where.error(key, f"must be a mapping, got {show_value(value)}")
        return dict(value)
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, (list, tuple)):
            raise where.error(key, f"must be a list, got {show_value(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_entry(v, args[0], key, i, where) for i, v in enumerate(value))
        if len(value) != len(args):
            raise where.error(key, f"must have {len(args)} entries, got {show_value(value)}")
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
            raise where.error(key, f"must be a finite float, got {show_value(value)}") from None
    name = getattr(annotation, "__name__", str(annotation))
    raise where.error(key, f"must be {name}, got {show_value(value)}")


def _entry(value: Any, annotation: Any, key: str, index: int, where: Where) -> Any:
    """Convert entry ``index`` of tuple field ``key`` (errors name ``key[index]``)."""
    try:
        return _convert(value, annotation, key, where)
    except ConfigError:
        name = getattr(annotation, "__name__", str(annotation))
        raise where.error(key, f"[{index}] must be {name}, got {show_value(value)}") from None


def _build(cls: type, data: Mapping[str, Any], prefix: str, where: Where) -> Any:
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


def config_class(data: Mapping[str, Any], where: Where | None = None) -> type[TrainConfig]:
    """The class a config mapping loads as: the core's on ``env.id``, else its system's.

    A mapping that names a scenario env (``env.id``) is a :class:`TrainConfig`; otherwise it
    is on the built-in system ``system`` names (:data:`frarl.registration.DEFAULT_SYSTEM`
    when it names none), whose client declares the class
    (:data:`frarl.registration.SYSTEM_CONFIGS`, imported now). A ``system`` that is no
    built-in system's name also gets the core's class, whose checks refuse it at its line.

    Raises:
        ConfigError: If the system's client cannot be imported.
    """
    env = data.get("env")
    if isinstance(env, Mapping) and env.get("id") is not None:
        return TrainConfig
    system = data.get("system", DEFAULT_SYSTEM)
    if not isinstance(system, str) or system not in SYSTEMS:
        return TrainConfig
    try:
        cls: type[TrainConfig] = system_config(system)
    except ImportError as exc:
        given = "" if "system" in data else " (the default: the config names no env.id)"
        raise (where or Where("<config>")).error(
            "system",
            f"is {system!r}{given}, whose client cannot be imported: {shorten(str(exc), 200)}",
        ) from None
    return cls


def config_from_dict(
    data: Mapping[str, Any] | None,
    *,
    where: str = "<config>",
    lines: Mapping[str, int] | None = None,
) -> TrainConfig:
    """Build and validate a :class:`TrainConfig` from a plain mapping (a parsed YAML file).

    The class (the core's, or a built-in system's subclass) is :func:`config_class`'s, so a
    key of another system's (``env.standstill`` on ``env.id``) is an unknown key.

    Args:
        data: Nested mapping of config keys; None means all defaults (of the default system).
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
    place = Where(where, lines or {})
    cfg: TrainConfig = _build(config_class(data, place), data, "", place)
    _check_values(cfg, place)
    return cfg


def without_pre_split_keys(data: Any) -> Any:
    """A scenario env's run config written before the schema split, as the core reads it.

    Until the car-following keys moved to their client's classes, every ``config.yaml`` a run
    wrote held them, and ``system: ba``, on ``env.id`` too, where nothing read them. Here
    those keys are dropped where they hold the default of :data:`DEFAULT_SYSTEM`'s config
    (what such a run wrote, since no scenario env could set them), and ``system: ba`` with
    them. A key with any other value stays, and the load refuses it at its line as it refuses
    it in a config a user writes. Anything not on ``env.id``, or without such keys, comes back
    unchanged (no client is imported for it).
    """
    env = data.get("env") if isinstance(data, Mapping) else None
    if not isinstance(env, Mapping) or env.get("id") is None:
        return data
    core = config_to_dict(TrainConfig(env=EnvConfig(id=str(env["id"]))))
    extra = {
        section: set(values) - set(core.get(section, {}))
        for section, values in data.items()
        if isinstance(values, Mapping) and isinstance(core.get(section), dict)
    }
    if data.get("system") != DEFAULT_SYSTEM and not any(extra.values()):
        return data
    defaults = config_to_dict(system_config(DEFAULT_SYSTEM)())
    out = {key: dict(value) if key in extra else value for key, value in data.items()}
    if out.get("system") == DEFAULT_SYSTEM:
        out["system"] = None
    for section, keys in extra.items():
        for key in keys:
            if key in defaults.get(section, {}) and out[section][key] == defaults[section][key]:
                del out[section][key]
    return out


def load_config(path: str | Path, *, run_folder: bool = False) -> TrainConfig:
    """Read a YAML config file into a validated :class:`TrainConfig`.

    The file is read with :class:`~frarl.training.config_yaml.ConfigLoader` (plain data, no
    duplicate keys, YAML 1.2 floats, bounded in bytes, depth and alias-expanded nodes); errors
    name the file and, where the key is known, its line. Relative file paths in it (its
    class's ``SCHEMA.path_keys``) are read from the file's folder (:func:`resolve_paths`).
    With ``run_folder`` (a run's own ``config.yaml``), a scenario env's run written before the
    schema split loads as well (:func:`without_pre_split_keys`).

    Raises:
        ConfigError: If the file is missing, too large, not UTF-8 or valid YAML, empty, or has
            bad keys or values, or a file it names does not exist.
    """
    path = Path(path)
    data, node = parse_config_yaml(read_config_text(path), str(path))
    if run_folder:
        data = without_pre_split_keys(data)
    if data is None or (isinstance(data, Mapping) and not data):
        raise ConfigError(
            f"{path}: the config is empty; state at least its method (method: ppo, rarl or "
            "frarl): every other key has a default, and an empty file would start a full "
            f"{TrainConfig.total_steps:,}-step run"
        )
    lines = key_lines(node)
    cfg = config_from_dict(data, where=str(path), lines=lines)
    return resolve_paths(cfg, path.parent, where=Where(str(path), lines))


def resolve_paths(
    cfg: TrainConfig, folder: str | Path, *, where: Where | None = None
) -> TrainConfig:
    """``cfg`` with its ``SCHEMA.path_keys`` absolute, relative ones read from ``folder``.

    The absolute paths are what a run folder's ``config.yaml`` records, so ``frarl evaluate``,
    ``falsify`` and ``train --resume`` find the files from any working directory.

    Raises:
        ConfigError: Naming the key (and its line), if the file or folder does not exist.
    """
    where = where or Where(str(folder))
    base = Path(folder).absolute()
    sections: dict[str, dict[str, str]] = {}
    for key, kind in type(cfg).SCHEMA.path_keys.items():
        section, name = key.split(".")
        value = getattr(getattr(cfg, section), name)
        if value is None:
            continue
        try:
            path = base / Path(value).expanduser()  # an absolute value stays as it is
            found = path.is_file() if kind == "file" else path.is_dir()
        except (OSError, RuntimeError, ValueError) as exc:  # ~nobody, a too-long name, a NUL
            raise where.error(
                key, f"{show_value(value)} cannot be looked up: {shorten(str(exc), 200)}"
            ) from None
        if not found:
            raise where.error(
                key,
                f"{show_value(value)} is not a {kind}: looked for {shorten(str(path), 200)} (a "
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
    return cfg.env.id if cfg.env.id is not None else str(cfg.system)


def config_to_dict(cfg: TrainConfig) -> dict[str, Any]:
    """Return the config as plain YAML-able data (tuples become lists)."""

    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value

    return {k: plain(v) for k, v in dataclasses.asdict(cfg).items()}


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
    _check_values(new, Where(where, {}, labels or {}))
    return new
