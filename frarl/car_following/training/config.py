"""The config of a car-following run (``system: ba|acc``): the core's classes, specialised.

:data:`frarl.registration.SYSTEM_CONFIGS` names :class:`CarFollowingConfig` for both systems,
so :func:`frarl.training.config.config_from_dict` loads a mapping that names no ``env.id`` as
one: the core's :class:`~frarl.training.config.TrainConfig` with ``system`` (default ``ba``)
and three sections that add the car-following keys (the native VecEnv's scenarios, reward
terms and standstill world; the leader's acceleration of RARL's adversary; the falsifier's
search space of eq. (7)). Their checks extend the core's (:data:`SCHEMA`,
:meth:`CarFollowingConfig.check`). The YAML surface is the one these keys always had
(tests/frarl/training/test_config_golden.py).

>>> from frarl.training.config import config_from_dict
>>> cfg = config_from_dict({"method": "frarl", "system": "acc", "env": {"standstill": "hold"}})
>>> type(cfg).__name__, cfg.env.standstill, cfg.falsification.accel_bounds
('CarFollowingConfig', 'hold', (-10.0, 3.0))
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from frarl.car_following.cli_options import SPACES
from frarl.registration import CAR_FOLLOWING_MAX_STEPS, STANDSTILL_MODES
from frarl.training.config import (
    EnvConfig,
    FalsificationConfig,
    RARLConfig,
    Schema,
    TrainConfig,
    Where,
    show_value,
)
from frarl.training.config_ranges import FINITE, SEED, Range, count_range
from frarl.training.env_kwargs import car_following_kwargs_problem
from mtlfalsify.errors import did_you_mean

#: The named falsification search spaces (``falsification.spaces``, ``frarl falsify --space``;
#: :data:`frarl.car_following.training.envs.SPACES`).
SEARCH_SPACES: tuple[str, ...] = SPACES

#: Largest synthetic data set [93,454]: 2 KB of float32 leader accelerations per trajectory.
MAX_TRAJECTORIES = 10**6
#: Most leader-acceleration control points: one per sample of the 20 s horizon at 25 Hz [11].
MAX_CONTROL_POINTS = CAR_FOLLOWING_MAX_STEPS + 1


def _upto(name: str, lo: int, what: str) -> Range:
    """A count from ``lo`` to this module's constant ``name``, whose error names it."""
    return count_range(f"{__name__}.{name}", globals()[name], lo, what)


@dataclasses.dataclass(frozen=True)
class CarFollowingEnvConfig(EnvConfig):
    """The training environment: ``n_envs`` vehicle pairs of the native batched VecEnv.

    ``id`` stays None and ``kwargs`` empty (a config with ``env.id`` is a scenario env's).

    Attributes:
        scenarios: Scenario source for the leader: ``synthetic`` (built-in generator) or
            ``highd`` (needs ``highd_path``).
        highd_path: Folder of a HighD copy, for ``scenarios: highd``.
        n_trajectories: Size of the synthetic data set (None: the library default, 93,454).
        data_seed: Seed of the synthetic generator and of the train/test split.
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

    scenarios: str = "synthetic"
    highd_path: str | None = None
    n_trajectories: int | None = None
    data_seed: int = 0
    safe_distance_weight: float = 0.0
    action_rate_weight: float = 0.0
    keep_up_bonus: float = 0.0
    standstill: str = "reverse"


@dataclasses.dataclass(frozen=True)
class CarFollowingRARLConfig(RARLConfig):
    """RARL (Pinto et al. 2017): a PPO adversary drives the leader's acceleration.

    Attributes:
        accel_bounds: The adversary's leader acceleration range in m/s^2 (same as the
            falsifier's input range).
    """

    accel_bounds: tuple[float, float] = (-10.0, 3.0)


@dataclasses.dataclass(frozen=True)
class CarFollowingFalsificationConfig(FalsificationConfig):
    """The FRARL adversary's search space of eq. (7) (``spec`` None: the system's own).

    ``spec`` None selects ``specs/frarl/<system>.mtl``
    (:func:`frarl.car_following.training.envs.spec_for`).

    Attributes:
        control_points: Leader acceleration control points over the 20 s horizon (11: a
            knot every 2 s).
        interpolation: Control-point interpolation (``constant``, ``linear``, ``pchip``).
        accel_bounds: Leader acceleration range in m/s^2.
        gap_bounds: Range of the initial gap above the safe distance, m (paper: [0, 40]).
        velocity_bounds: Range of the leader's initial velocity, m/s.
        spaces: Issue 12: the named search spaces the falsifier attacks in turn, round r
            using ``spaces[r % len(spaces)]`` (``train``: the fields above; ``rich``:
            :data:`frarl.car_following.training.envs.SPACES`).
    """

    control_points: int = 11
    interpolation: str = "pchip"
    accel_bounds: tuple[float, float] = (-10.0, 3.0)
    gap_bounds: tuple[float, float] = (0.0, 40.0)
    velocity_bounds: tuple[float, float] = (10.0, 40.0)
    spaces: tuple[str, ...] = ("train",)


#: The checks of a car-following config: the core's and those of the keys added here.
SCHEMA = TrainConfig.SCHEMA.extend(
    choices={
        "env.scenarios": ("synthetic", "highd"),
        "env.standstill": STANDSTILL_MODES,
        "falsification.interpolation": ("constant", "linear", "pchip"),
    },
    ranges={
        "env.n_trajectories": _upto(
            "MAX_TRAJECTORIES",
            2,
            "the training (70 %) and test splits need one each; null: the default size",
        ),
        "env.data_seed": SEED,
        "env.safe_distance_weight": Range(0.0, why="a reward weight"),
        "env.action_rate_weight": Range(0.0, why="a reward weight"),
        "env.keep_up_bonus": Range(0.0, why="a reward weight"),
        "rarl.accel_bounds": FINITE,
        "falsification.control_points": _upto(
            "MAX_CONTROL_POINTS", 1, "at most one per sample of the 20 s horizon"
        ),
        "falsification.accel_bounds": FINITE,
        "falsification.gap_bounds": Range(0.0, why="metres above the safe distance"),
        "falsification.velocity_bounds": Range(0.0, why="a velocity, m/s"),
    },
    path_strings=("env.highd_path",),
    path_keys={"env.highd_path": "folder"},
    intervals=(
        "rarl.accel_bounds",
        "falsification.accel_bounds",
        "falsification.gap_bounds",
        "falsification.velocity_bounds",
    ),
    non_empty=("falsification.spaces",),
)

#: The keys of ``env`` that set a car-following env (``env.kwargs`` is a scenario env's).
ENV_KEYS = tuple(
    f.name for f in dataclasses.fields(CarFollowingEnvConfig) if f.name not in ("id", "kwargs")
)


@dataclasses.dataclass(frozen=True)
class CarFollowingConfig(TrainConfig):
    """A car-following run: braking assistance (``ba``) or adaptive cruise control (``acc``).

    Attributes:
        system: ``ba`` (braking assistance) or ``acc`` (adaptive cruise control).
        env: The native VecEnv (:class:`CarFollowingEnvConfig`).
        rarl: RARL's adversary on the leader (:class:`CarFollowingRARLConfig`).
        falsification: FRARL's adversary on eq. (7)'s space
            (:class:`CarFollowingFalsificationConfig`).
    """

    SCHEMA: ClassVar[Schema] = SCHEMA

    system: str = "ba"
    env: CarFollowingEnvConfig = dataclasses.field(default_factory=CarFollowingEnvConfig)
    rarl: CarFollowingRARLConfig = dataclasses.field(default_factory=CarFollowingRARLConfig)
    falsification: CarFollowingFalsificationConfig = dataclasses.field(
        default_factory=CarFollowingFalsificationConfig
    )

    def check(self, where: Where) -> None:
        """The core's checks, then: named search spaces, HighD's folder, no ``env.kwargs``.

        Raises:
            ConfigError: Located at the key by ``where``.
        """
        super().check(where)
        for name in self.falsification.spaces:
            if name not in SEARCH_SPACES:
                raise where.error(
                    "falsification.spaces",
                    f"has {show_value(name)}{did_you_mean(name, SEARCH_SPACES)} "
                    f"(allowed: {', '.join(SEARCH_SPACES)})",
                )
        if self.env.scenarios == "highd" and self.env.highd_path is None:
            raise where.error("env.scenarios", "'highd' needs env.highd_path")
        problem = car_following_kwargs_problem(self.env.kwargs, ENV_KEYS)
        if problem is not None:
            key = f"env.kwargs.{problem[0]}"
            raise where.error(key, f"{where.name(key)}: {problem[1]}", named=False)
