"""Evaluation of trained policies: batched deterministic rollouts and the paper's metrics."""

from frarl.car_following.evaluation.evaluate import evaluate, system_specs
from frarl.car_following.evaluation.metrics import (
    EvaluationMetrics,
    RobustnessSummary,
    summarize_episodes,
)

__all__ = [
    "EvaluationMetrics",
    "RobustnessSummary",
    "evaluate",
    "summarize_episodes",
    "system_specs",
]
