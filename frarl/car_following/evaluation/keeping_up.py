"""Whether a policy keeps up with the leader: its speed and gap over a recorded rollout.

Issue 26 item 2: "no win by timidity". In the holding-brake world braking to a stop is safe
by construction and BA's reward (eq. 13) pays nothing for progress, so a policy can fail no
scenario by never following the leader. :func:`keeping_up` measures what a falsifier and the
reward do not: the ego's mean speed as a share of the leader's over every driven step,

    speed_ratio = sum_{i, t} v_ego[i, t] / sum_{i, t} v_lead[i, t],   1 <= t <= steps_i,

(the ratio of the two mean speeds over the same steps: a stop-and-go leader weighs each
second alike), and the distribution of the gap and of the margin ``gap - s_safe`` (eq. 12)
over those steps.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from frarl.car_following.envs.rollout import RolloutResult
from mtlfalsify.errors import ConfigError

#: The gap quantiles reported (10th percentile, median, 90th percentile).
GAP_QUANTILES = (0.1, 0.5, 0.9)


@dataclass(frozen=True)
class KeepingUp:
    """How a policy follows the leader over a set of episodes.

    Attributes:
        speed_ratio: Mean ego speed over mean leader speed on the driven steps.
        ego_speed: The ego's mean speed there, m/s.
        lead_speed: The leader's mean speed there, m/s.
        gap_p10: The 10th percentile of the gap there, m.
        gap_median: The median gap, m.
        gap_p90: The 90th percentile of the gap, m.
        margin_median: The median of ``gap - s_safe`` (eq. 12), m.
        steps: The number of driven steps.
    """

    speed_ratio: float
    ego_speed: float
    lead_speed: float
    gap_p10: float
    gap_median: float
    gap_p90: float
    margin_median: float
    steps: int

    def to_dict(self) -> dict[str, float]:
        """The fields, for JSON and tables."""
        return asdict(self)


def keeping_up(result: RolloutResult) -> KeepingUp:
    """The speed ratio and gap distribution of a recorded rollout (see the module).

    Step t of episode i (1 <= t <= steps_i) is sample t of its trace, the state after the
    step (as the rewards read it).

    Raises:
        ConfigError: If the rollout was not recorded (``rollout(..., record=True)``), nothing
            was driven, or the leader never moved (the ratio is undefined).
    """
    driven, (gap, s_safe, v_ego, v_lead) = result.driven("gap", "s_safe", "v_ego", "v_lead")
    gaps = gap[driven]
    if not gaps.size:
        raise ConfigError("keeping_up: no driven step in the rollout")
    lead = float(v_lead[driven].sum())
    if not lead > 0.0:
        raise ConfigError("keeping_up: the leader never moved (speed ratio undefined)")
    ego = float(v_ego[driven].sum())
    p10, median, p90 = np.quantile(gaps, GAP_QUANTILES)
    return KeepingUp(
        speed_ratio=ego / lead,
        ego_speed=ego / gaps.size,
        lead_speed=lead / gaps.size,
        gap_p10=float(p10),
        gap_median=float(median),
        gap_p90=float(p90),
        margin_median=float(np.median((gap - s_safe)[driven])),
        steps=int(gaps.size),
    )
