"""Evaluation metrics of a policy over a scenario set (the paper's "Evaluation" section).

From one episode per scenario the paper reports the rate of collisions and of reverse driving
(Tables II and III), the episode reward and the number of steps violating the safe distance
(Figs. 4 and 5). We add the distribution of the safety specs' robustness (``rho < 0`` is a
violation), so an evaluation also says *how close* the safe episodes came to failing.

Definitions, for N episodes with outcome o_i, return R_i = sum_t r_t and trace y_i:

- collision rate = #{i : o_i = collision} / N, reverse rate = #{i : o_i = reverse} / N
  (an episode ends at its first failure, so the two are disjoint);
- mean reward = sum_i R_i / N;
- safe-distance violations = sum_i #{t : gap_t < s_safe_t} / N, counted over the samples
  after each step (the states the reward of eq. 14 is computed on);
- robustness of spec phi: rho_i = [[phi]](y_i, 0); we report min, mean, 5% quantile, median
  and the violated rate #{i : rho_i < 0} / N.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from frarl.car_following.envs.dynamics import Outcome
from mtlfalsify.errors import ConfigError

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class RobustnessSummary:
    """Distribution of one spec's robustness over the episodes.

    Attributes:
        min: Smallest robustness (the most violating episode).
        mean: Mean robustness.
        q05: 5% quantile.
        median: Median.
        violated_rate: Fraction of episodes with robustness < 0.
    """

    min: float
    mean: float
    q05: float
    median: float
    violated_rate: float

    @classmethod
    def of(cls, rho: ArrayLike) -> RobustnessSummary:
        """Summarise robustness values (``+inf``, e.g. of an empty window, is kept as is)."""
        r = np.asarray(rho, dtype=np.float64)
        finite = r[np.isfinite(r)]
        mean = float(finite.mean()) if finite.size else float(r.mean())
        return cls(
            min=float(r.min()),
            mean=mean,
            q05=float(np.quantile(r, 0.05)),
            median=float(np.median(r)),
            violated_rate=float(np.mean(r < 0)),
        )


@dataclass(frozen=True)
class EvaluationMetrics:
    """Metrics of one policy over one scenario set (see the module docstring).

    Attributes:
        scenarios: Name of the scenario set.
        n_episodes: N.
        collision_rate: Fraction of episodes ending in a collision.
        reverse_rate: Fraction of episodes ending in reverse driving.
        mean_reward: Mean episode return.
        mean_safe_distance_violations: Mean number of steps with gap < s_safe per episode.
        mean_length: Mean episode length in steps.
        robustness: Spec name -> robustness distribution.
    """

    scenarios: str
    n_episodes: int
    collision_rate: float
    reverse_rate: float
    mean_reward: float
    mean_safe_distance_violations: float
    mean_length: float
    robustness: Mapping[str, RobustnessSummary] = field(default_factory=dict)

    @property
    def failure_rate(self) -> float:
        """Collision rate + reverse rate (disjoint events)."""
        return self.collision_rate + self.reverse_rate

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-able dict (schema version 1); infinities become strings.

        ``min_robustness`` and ``violated_rate`` are the worst over all specs (for tables).
        """

        def clean(x: float) -> float | str:
            return x if np.isfinite(x) else ("Infinity" if x > 0 else "-Infinity")

        worst = min((s.min for s in self.robustness.values()), default=float("nan"))
        out: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "scenarios": self.scenarios,
            "n_episodes": self.n_episodes,
            "collision_rate": self.collision_rate,
            "reverse_rate": self.reverse_rate,
            "mean_reward": self.mean_reward,
            "mean_safe_distance_violations": self.mean_safe_distance_violations,
            "mean_length": self.mean_length,
        }
        if self.robustness:
            out["min_robustness"] = clean(worst)
            out["violated_rate"] = max(s.violated_rate for s in self.robustness.values())
            out["robustness"] = {
                name: {k: clean(v) for k, v in s.__dict__.items()}
                for name, s in self.robustness.items()
            }
        return out


def summarize_episodes(
    scenarios: str,
    outcomes: ArrayLike,
    returns: ArrayLike,
    safe_violation_steps: ArrayLike,
    lengths: ArrayLike,
    robustness: Mapping[str, ArrayLike] | None = None,
) -> EvaluationMetrics:
    """Reduce per-episode results to :class:`EvaluationMetrics`.

    Args:
        scenarios: Name of the scenario set.
        outcomes: Final :class:`~frarl.car_following.envs.dynamics.Outcome` code per episode, (N,).
        returns: Episode return per episode, (N,).
        safe_violation_steps: Steps with gap < s_safe per episode, (N,).
        lengths: Episode length in steps, (N,).
        robustness: Spec name -> robustness per episode, (N,).
    """
    o = np.asarray(outcomes)
    n = int(o.size)
    if n == 0:
        raise ConfigError(f"{scenarios}: cannot evaluate an empty scenario set")
    return EvaluationMetrics(
        scenarios=scenarios,
        n_episodes=n,
        collision_rate=float(np.mean(o == Outcome.COLLISION)),
        reverse_rate=float(np.mean(o == Outcome.REVERSE)),
        mean_reward=float(np.mean(returns)),
        mean_safe_distance_violations=float(np.mean(safe_violation_steps)),
        mean_length=float(np.mean(lengths)),
        robustness={k: RobustnessSummary.of(v) for k, v in (robustness or {}).items()},
    )
