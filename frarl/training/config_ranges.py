"""The allowed values of a config's numbers and strings: :class:`Range` and :data:`RANGES`.

Bounds come from what a number means (a discount factor is in [0, 1], a seed is an unsigned
32-bit integer) and, for sizes, from what a machine can hold: every count has an upper bound,
a named constant here (``MAX_...``), far above what a run uses (the paper's value in
brackets) and below what would exhaust memory or run for years, so a typo'd or hostile size
is a located error when the config loads instead of a ``MemoryError`` once training started.
:mod:`frarl.training.config` checks each field against its entry; a client's config class
adds the entries of its own fields (:class:`frarl.training.config.Schema`).

>>> RANGES["ppo.gamma"].describe(), RANGES["seed"].contains(10**400)
('in [0, 1]', False)
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Range:
    """The allowed values of a numeric config field (each entry of a tuple field).

    Every float must also be finite (no ``.nan``, ``.inf``), whatever its range.

    Attributes:
        lo: Lower bound (None: unbounded).
        hi: Upper bound (None: unbounded).
        lo_open: Exclude ``lo`` itself.
        hi_open: Exclude ``hi`` itself.
        why: What the bound means, quoted in the error.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    why: str = ""

    def contains(self, value: float) -> bool:
        """Whether ``value`` is finite and inside the range (ints compared exactly, any size)."""
        if isinstance(value, float) and not math.isfinite(value):
            return False
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        return self.hi is None or not (value > self.hi or (self.hi_open and value == self.hi))

    def describe(self) -> str:
        """The range in words, e.g. ``in (0, 1]`` or ``>= 1``."""
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"in {left}{_number(self.lo)}, {_number(self.hi)}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {_number(self.lo)}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {_number(self.hi)}"
        return "finite"


def _number(value: float) -> str:
    """``4294967295`` for integral bounds, ``0.5`` otherwise (never ``4.29497e+09``)."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


#: numpy and torch seeds are unsigned 32-bit integers.
SEED = Range(0, 2**32 - 1, why="a seed is an unsigned 32-bit integer")
_UNIT = Range(0.0, 1.0)
#: Any finite number (every float field's bound unless it has its own).
FINITE = Range()

#: Most protagonist steps of one run [10^6]; also bounds every step count and period.
MAX_TOTAL_STEPS = 10**11
#: Most environment steps in one PPO rollout, ``ppo.n_steps * env.n_envs`` [2,048]; SB3's
#: rollout buffer holds each step's observation, action, reward, value and advantage.
MAX_ROLLOUT_STEPS = 2**22
#: Most envs simulated in parallel [16]; a user env's copies are separate Python objects.
MAX_N_ENVS = 4096
#: Widest hidden layer [64] and most hidden layers [2] of the policy and value networks.
MAX_LAYER_WIDTH = 4096
MAX_LAYERS = 16
#: Most scenarios held at once: a falsification round's, the pool, its perturbations, an
#: evaluation subset [10, 10, 0, 1,000]; each is a whole episode.
MAX_SCENARIOS = 10**6
#: Most iterations, rounds and runs counted by a setting (PPO epochs, RARL iterations per
#: round, falsifier runs per round, certificate rounds, checkpoints kept) [at most 20].
MAX_REPEATS = 10**6
#: Most simulations of one falsifier run [500].
MAX_BUDGET = 10**9
#: Longest path string (``falsification.spec``, ``init_model``, a client's paths): Linux's
#: PATH_MAX. Every other string (a method, a device, an env id) is a name, at most
#: :data:`MAX_NAME_CHARS`.
MAX_PATH_CHARS = 4096
MAX_NAME_CHARS = 256
#: Longest file or folder name in a path, in UTF-8 bytes: Linux's NAME_MAX (a longer one is an
#: OS error, ENAMETOOLONG, wherever the path is used).
MAX_PATH_COMPONENT_BYTES = 255


def count_range(constant: str, hi: int, lo: int = 1, what: str = "") -> Range:
    """A count from ``lo`` to ``hi``, whose error names the constant (dotted) that holds ``hi``."""
    return Range(lo, hi, why=f"{what}; {constant}" if what else constant)


def _upto(name: str, lo: int = 1, what: str = "") -> Range:
    """A count from ``lo`` to this module's constant ``name``, whose error names it."""
    return count_range(f"frarl.training.config_ranges.{name}", globals()[name], lo, what)


_STEPS = _upto("MAX_TOTAL_STEPS", 0, "0 disables it")
_REPEATS = _upto("MAX_REPEATS")
_SCENARIO_COUNT = _upto("MAX_SCENARIOS")
_OFF = "0: off"


#: Range of every numeric field, by dotted key; a test checks that each int/float field of
#: the config (tuple entries included) has one, and each int field an upper bound, so a new
#: field cannot skip its check.
RANGES: dict[str, Range] = {
    "total_steps": _upto("MAX_TOTAL_STEPS"),
    "warmup_steps": _STEPS,
    "seed": SEED,
    "ppo.learning_rate": Range(0.0, 1.0, lo_open=True, why="an Adam step size"),
    "ppo.n_steps": _upto("MAX_ROLLOUT_STEPS"),
    "ppo.batch_size": _upto("MAX_ROLLOUT_STEPS"),
    "ppo.n_epochs": _REPEATS,
    "ppo.gamma": Range(0.0, 1.0, why="a discount factor"),
    "ppo.gae_lambda": Range(0.0, 1.0, why="GAE's lambda, eq. (15)"),
    "ppo.clip_range": Range(0.0, 1.0, lo_open=True, why="PPO's clipping epsilon, eq. (16)"),
    "ppo.ent_coef": Range(0.0, why="a loss weight"),
    "ppo.vf_coef": Range(0.0, why="a loss weight"),
    "ppo.max_grad_norm": Range(0.0, lo_open=True, why="a gradient norm"),
    "ppo.hidden_sizes": _upto("MAX_LAYER_WIDTH", 1, "a layer width"),
    "ppo.log_std_init": Range(
        -20.0, 2.0, why="initial action noise exp(.); actions are in [-1, 1]"
    ),
    "env.n_envs": _upto("MAX_N_ENVS"),
    "rarl.protagonist_iterations": _REPEATS,
    "rarl.adversary_iterations": _REPEATS,
    "falsification.every_iterations": _REPEATS,
    "falsification.n_scenarios": _SCENARIO_COUNT,
    "falsification.budget": _upto("MAX_BUDGET"),
    "falsification.max_runs": _REPEATS,
    "falsification.mixing_ratio": _UNIT,
    "falsification.pool_size": _SCENARIO_COUNT,
    "falsification.seed": SEED,
    "falsification.replay_worst": _upto("MAX_SCENARIOS", 0, _OFF),
    "falsification.perturbations": _upto("MAX_SCENARIOS", 0, _OFF),
    "falsification.perturbation_scale": Range(0.0, 1.0, why="a fraction of each range"),
    "falsification.certify_rounds": _upto("MAX_REPEATS", 0, _OFF),
    "falsification.certify_min_steps": _STEPS,
    "ppo.log_std_final": Range(-20.0, 2.0, why="a log standard deviation"),
    "evaluation.every_steps": _STEPS,
    "evaluation.n_scenarios": _SCENARIO_COUNT,
    "evaluation.seed": SEED,
    "checkpoint.every_steps": _STEPS,
    "checkpoint.keep": _REPEATS,
}

#: String fields that name a file or folder (at most :data:`MAX_PATH_CHARS` characters).
PATH_STRINGS = ("falsification.spec", "init_model")
