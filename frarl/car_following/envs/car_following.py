"""The gymnasium environment of the BA and ACC systems (paper, section "Environment").

One ego/leader pair, stepped by the batched simulator with B = 1, so the env and every
batched path share one implementation of the physics.

>>> import numpy as np
>>> from frarl.car_following.scenarios import ScenarioSet
>>> env = CarFollowingEnv("acc", ScenarioSet(np.zeros((1, 500)), [30.0], [20.0]))
>>> obs, info = env.reset(seed=0)
>>> [round(float(x), 3) for x in obs], info["gap"]
([0.4, 0.0, 1.0, 0.0, 0.0], 20.0)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from frarl.car_following.envs.dynamics import (
    DEFAULT_PARAMS,
    OBSERVATION_BOUND,
    SIGNAL_NAMES,
    CarFollowingBatch,
    CarFollowingParams,
    Outcome,
    action_to_accel,
)
from frarl.car_following.envs.monitoring import EpisodeMonitor
from frarl.car_following.envs.render import HumanViewer, draw_frame
from frarl.car_following.envs.rewards import check_system, training_reward
from frarl.car_following.scenarios.adversarial import scenarios_from_values
from frarl.car_following.scenarios.base import Scenario, ScenarioSet, ScenarioSource
from mtlfalsify.errors import ConfigError
from mtlfalsify.trace import Trace

TERMINAL = (Outcome.COLLISION, Outcome.REVERSE)


def observation_space() -> spaces.Box:
    """The float32 Box of the 5 scaled Table I features (bounds +-OBSERVATION_BOUND)."""
    return spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, shape=(5,), dtype=np.float32)


def action_space() -> spaces.Box:
    """The normalised ego action Box [-1, 1] (float32), mapped by ``action_to_accel``."""
    return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def default_scenarios() -> ScenarioSource:
    """The training split of the synthetic naturalistic dataset (generated once, cached)."""
    from frarl.car_following.scenarios.synthetic import naturalistic_split

    return naturalistic_split("train")


class CarFollowingEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Car following on a straight 600 m lane behind a scripted leading vehicle.

    ## Description
    The ego (the agent) follows a leader whose accelerations come from a scenario (synthetic
    naturalistic by default, HighD, random, or adversarial). ``system="ba"`` is the braking
    assistant (reward eq. 13), ``system="acc"`` adaptive cruise control (eq. 14). Physics,
    coordinates and constants: :mod:`frarl.car_following.envs.dynamics` (point masses, 25 Hz, exact
    constant-acceleration steps, gap = leader rear bumper - ego front bumper).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: u = +-1 are the ego acceleration bounds (default
    [-10, 10] m/s^2), piecewise linear with u = 0 -> 0 m/s^2.

    ## Observation Space
    ``Box(-50, 50, (5,), float32)``: Table I features (gap, v_ego - v_lead, v_ego, a_lead,
    a_ego) divided by (50 m, 10 m/s, 30 m/s, 10 m/s^2, 10 m/s^2); the accelerations are
    those applied over the previous step (0 after reset).

    ## Rewards
    BA: -1 on collision (gap <= 0) or reverse driving (v_ego < 0), else 0. ACC: the same, else
    -0.1 exp(-5 s / s_safe) if s < s_safe, else -0.05 exp(-5 v_ego / v_lead) if
    v_ego < v_lead, else 0 (:mod:`frarl.car_following.envs.rewards`).

    ## Starting State
    Ego at s = 10 m with the scenario's initial velocity (default: the leader's); leader at
    the scenario's gap, or at s_safe + U[0, 40] m when the scenario leaves it open, and never
    closer than max(s_safe, 1 m).

    ## Episode End
    Terminated on collision or reverse driving. Truncated when the leader's rear bumper
    reaches the lane end, or the leader's acceleration sequence runs out (500 steps, the
    same step at which ``max_episode_steps=500`` of the registered ids truncates).

    ## Arguments
    ``system`` ("ba" | "acc"), ``scenarios`` (a ScenarioSet or any ScenarioSource; None =
    the synthetic training split), ``params`` (:class:`CarFollowingParams`), ``render_mode``
    (None | "ansi" | "rgb_array" | "human"), ``monitor_specs`` (put each shipped spec's
    current robustness, from online monitors, in ``info["robustness"]``:
    :mod:`frarl.car_following.envs.monitoring`), ``safe_distance_weight`` (w: add the dense term
    ``w * (rho_t - rho_{t-1})`` of the safe-distance robustness to the reward; default 0),
    ``action_rate_weight`` (w: add the smoothness term ``-w ((a_t - a_{t-1}) / 20)^2`` of
    :func:`~frarl.car_following.envs.rewards.action_rate_term`; default 0), ``keep_up_bonus`` (b:
    add ``+b`` on the steps eq. (14) rewards with 0,
    :func:`~frarl.car_following.envs.rewards.keep_up_term`; default 0).
    ``reset(options={"scenario": Scenario |
    ScenarioSet})`` plays a given scenario; so does a mapping of what
    :func:`~frarl.car_following.envs.closed_loop.default_search_space` decodes (``gap_offset``,
    ``v_lead0``, ``a_lead``), and ``info["signals"]`` holds the current sample of every
    signal: the scenario-env protocol of ``docs/frarl_library.md``.
    :meth:`episode_trace` exports the episode as an :class:`mtlfalsify.Trace`.

    ## Version History
    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["ansi", "rgb_array", "human"],
        "render_fps": 25,
    }

    def __init__(
        self,
        system: str = "ba",
        scenarios: ScenarioSource | None = None,
        params: CarFollowingParams = DEFAULT_PARAMS,
        render_mode: str | None = None,
        monitor_specs: bool = False,
        safe_distance_weight: float = 0.0,
        action_rate_weight: float = 0.0,
        keep_up_bonus: float = 0.0,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            known = ", ".join(self.metadata["render_modes"])
            raise ConfigError(f"unknown render_mode '{render_mode}' (known: {known})")
        self.system = check_system(system)
        self.params = params
        self.render_mode = render_mode
        self._viewer: HumanViewer | None = None
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._scenarios = scenarios
        self._sim = CarFollowingBatch(1, params)
        self._record = np.zeros((params.max_steps + 1, len(SIGNAL_NAMES)))
        self._samples = 0
        # online monitors of the shipped specs (issue 13): info["robustness"], dense reward
        self.safe_distance_weight = float(safe_distance_weight)
        self.action_rate_weight = float(action_rate_weight)
        self.keep_up_bonus = float(keep_up_bonus)
        wanted = monitor_specs or self.safe_distance_weight != 0.0
        self._monitor = EpisodeMonitor(self.system, 1, params.dt) if wanted else None

    @property
    def scenarios(self) -> ScenarioSource:
        """Where reset draws scenarios from (the synthetic training split unless given)."""
        if self._scenarios is None:
            self._scenarios = default_scenarios()
        return self._scenarios

    def set_scenario_source(self, source: ScenarioSource) -> None:
        """Draw the scenarios of later resets from ``source``."""
        self._scenarios = source

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode with a scenario drawn with ``self.np_random`` (or the given one)."""
        super().reset(seed=seed)
        given = (options or {}).get("scenario")
        if given is None:
            scenario = self.scenarios.sample(1, self.np_random)
        elif isinstance(given, Scenario):
            scenario = ScenarioSet.from_scenarios([given])
        elif isinstance(given, ScenarioSet) and len(given) == 1:
            scenario = given
        elif isinstance(given, Mapping):  # the scenario-env protocol: what a SearchSpace decodes
            scenario = scenarios_from_values(given, self.params)
        else:
            raise ConfigError(
                "options['scenario'] must be a Scenario, a ScenarioSet of one, or a mapping "
                "{gap_offset or gap0, v_lead0, a_lead: value or array}"
            )
        self._sim.reset(
            scenario.gap0,
            scenario.v_lead0,
            scenario.v_ego0,
            np.asarray(scenario.lead_accel, dtype=np.float64),
            rng=self.np_random,
        )
        self._samples = 0
        self._store()
        if self._monitor is not None:
            self._monitor.restart(np.array([0]))
            self._monitor.update(self._sim.signals())
        if self.render_mode == "human":
            self.render()
        return self._sim.observe()[0], self._info(Outcome.RUNNING)

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply the ego acceleration for dt; see the class docstring for rewards and ends."""
        accel = action_to_accel(np.asarray(action).reshape(-1)[:1], self.params.ego_accel_bounds)
        sim = self._sim
        a_before = sim.a_ego.copy()
        outcome = Outcome(int(sim.step(accel)[0]))
        self._store()
        terminated = outcome in TERMINAL
        failed = np.array([terminated])
        reward = training_reward(
            self.system,
            failed,
            a_before,
            sim,
            self.params.ego_accel_bounds,
            action_rate_weight=self.action_rate_weight,
            keep_up_bonus=self.keep_up_bonus,
        )
        truncated = outcome in (Outcome.LANE_END, Outcome.TIME_LIMIT)
        reward = float(reward[0]) + self._monitor_step(terminated or truncated)
        if self.render_mode == "human":
            self.render()
        return sim.observe()[0], reward, terminated, truncated, self._info(outcome)

    def _monitor_step(self, ended: bool) -> float:
        """Feed the new sample to the spec monitors; return the dense safe-distance term."""
        monitor = self._monitor
        if monitor is None:
            return 0.0
        before = monitor.dense_value()
        monitor.update(self._sim.signals())
        if ended:
            monitor.finish(np.array([0]))
        return float(monitor.dense_term(before, self.safe_distance_weight)[0])

    def _store(self) -> None:
        if self._samples < self._record.shape[0]:
            signals = self._sim.signals()
            self._record[self._samples] = [signals[name][0] for name in SIGNAL_NAMES]
            self._samples += 1

    def _info(self, outcome: Outcome) -> dict[str, Any]:
        sim = self._sim
        gap, s_safe = float(sim.gap[0]), float(sim.s_safe[0])
        return {
            "outcome": outcome.name.lower(),
            "gap": gap,
            "s_safe": s_safe,
            "safe_distance_violation": gap < s_safe,
            "signals": {name: float(value[0]) for name, value in sim.signals().items()},
            **({} if self._monitor is None else {"robustness": self._monitor.values(0)}),
        }

    def episode_trace(self) -> Trace:
        """The episode so far as a Trace: times 0, 0.04, ..., signals ``SIGNAL_NAMES``."""
        n = self._samples
        times = np.arange(n) * self.params.dt
        return Trace(times, {name: self._record[:n, j] for j, name in enumerate(SIGNAL_NAMES)})

    def render(self) -> str | NDArray[np.uint8] | None:
        """Render the current state as ``render_mode`` asks (gymnasium's convention).

        ``"ansi"``: one line with time, gap, safe distance and both velocities;
        ``"rgb_array"``: a ``(64, 256, 3)`` uint8 top view
        (:func:`frarl.car_following.envs.render.draw_frame`); ``"human"``: that view in a matplotlib
        window (also drawn after every reset and step);
        None: nothing.
        """
        sim = self._sim
        if self.render_mode in ("rgb_array", "human"):
            frame = draw_frame(float(sim.s_ego[0]), float(sim.s_lead[0]), float(sim.s_safe[0]))
            if self.render_mode == "rgb_array":
                return frame
            if self._viewer is None:
                self._viewer = HumanViewer(self.metadata["render_fps"])
            self._viewer.show(frame)
            return None
        if self.render_mode != "ansi":
            return None
        return (
            f"t={sim.t[0] * self.params.dt:5.2f}s gap={sim.gap[0]:7.2f}m "
            f"s_safe={sim.s_safe[0]:6.2f}m v_ego={sim.v_ego[0]:6.2f} v_lead={sim.v_lead[0]:6.2f}"
        )

    def close(self) -> None:
        """Close the ``human`` window, if one is open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
