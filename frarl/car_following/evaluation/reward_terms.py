"""Where an ACC episode's reward goes: eq. (14) split into its cases over a recorded rollout.

Eq. (14) pays, per step (on the state after it): ``-1`` on a failure, ``-0.1 exp(-5 s /
s_safe)`` when too close (``gap < s_safe``), ``-0.05 exp(-5 v_ego / v_lead)`` when slower than
the leader at a safe distance, else 0. :func:`acc_reward_terms` sums each case per episode
(their sum is the episode's return) and says how the policy drives on the slow steps, which
is how "winning by timidity" shows (issue 12, target 4): a policy can lose reward with no
failure and no violation at all, by never catching up with the leader.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from frarl.car_following.envs.dynamics import Outcome
from frarl.car_following.envs.rewards import acc_cases, acc_reward
from frarl.car_following.envs.rollout import RolloutResult


@dataclass(frozen=True)
class AccRewardTerms:
    """Eq. (14) per case, mean over episodes (each a sum over the episode's steps).

    Attributes:
        failure: Mean failure term (-1 x the failed share).
        too_close: Mean of the ``gap < s_safe`` term.
        too_slow: Mean of the ``v_ego < v_lead`` term.
        close_share: Share of all steps in the too-close case.
        slow_share: Share of all steps in the too-slow case.
        slow_speed_ratio: Median ``v_ego / v_lead`` over the too-slow steps (NaN if none).
        margin_median: Median ``gap - s_safe`` over all steps, m.
    """

    failure: float
    too_close: float
    too_slow: float
    close_share: float
    slow_share: float
    slow_speed_ratio: float
    margin_median: float

    @property
    def mean_reward(self) -> float:
        """The mean episode return: the three terms' sum."""
        return self.failure + self.too_close + self.too_slow

    def to_dict(self) -> dict[str, float]:
        """The fields and ``mean_reward``, for JSON."""
        return {**asdict(self), "mean_reward": self.mean_reward}


def acc_reward_terms(result: RolloutResult) -> AccRewardTerms:
    """Split the returns of a recorded ACC rollout (``rollout(..., record=True)``) by case.

    Step t of episode i (1 <= t <= steps_i) is rewarded on sample t of its trace; the last
    step of a failed episode is its failure.

    Raises:
        ConfigError: If the rollout was not recorded.
    """
    rewarded, (gap, s_safe, v_ego, v_lead) = result.driven("gap", "s_safe", "v_ego", "v_lead")
    t = np.arange(gap.shape[1])[None, :]
    steps = result.steps[:, None]
    failed_episode = np.isin(result.outcomes, [Outcome.COLLISION, Outcome.REVERSE])
    failed = rewarded & (t == steps) & failed_episode[:, None]
    with np.errstate(invalid="ignore"):  # samples after an episode's end are not compared
        close, slow = acc_cases(failed, gap, s_safe, v_ego, v_lead)
        close, slow = close & rewarded, slow & rewarded
        reward = acc_reward(failed, gap, s_safe, v_ego, v_lead)
    n_steps = max(int(rewarded.sum()), 1)
    episodes = max(len(result), 1)
    ratio = (v_ego / np.where(slow, v_lead, 1.0))[slow]
    return AccRewardTerms(
        failure=float(-failed.sum()) / episodes,  # int negation: no -0.0
        too_close=float(np.where(close, reward, 0.0).sum()) / episodes,
        too_slow=float(np.where(slow, reward, 0.0).sum()) / episodes,
        close_share=float(close.sum()) / n_steps,
        slow_share=float(slow.sum()) / n_steps,
        slow_speed_ratio=float(np.median(ratio)) if ratio.size else float("nan"),
        margin_median=float(np.median((gap - s_safe)[rewarded])),
    )
