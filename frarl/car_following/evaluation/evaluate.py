"""``evaluate(policy, scenarios)``: deterministic batched rollouts reduced to the paper's metrics.

The paper evaluates deterministic policies (section "Evaluation": "during the evaluation and
falsification phases, deterministic policies are used") over the test split and over random
scenarios. :func:`evaluate` rolls the policy out over every scenario at once through
:func:`frarl.car_following.envs.rollout.rollout` (one batched simulator; the policy sees all running
cars in one forward pass per step) and reduces the episodes with
:func:`frarl.car_following.evaluation.metrics.summarize_episodes`. With ``specs`` the traces are
recorded and every spec of ``specs/frarl/<system>.mtl`` is monitored; traces are recorded in chunks
of ``chunk`` scenarios so memory stays bounded (8 signals x 501 samples x 8 bytes per scenario).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from frarl.car_following.envs.dynamics import DEFAULT_PARAMS, CarFollowingParams
from frarl.car_following.envs.rollout import rollout
from frarl.car_following.evaluation.metrics import EvaluationMetrics, summarize_episodes
from frarl.car_following.scenarios.base import ScenarioSet
from frarl.policy import deterministic_policy
from mtlfalsify.resources import shipped_spec
from mtlfalsify.spec import Spec, load_all

#: Scenarios per recorded chunk when specs are monitored (about 65 MB of trace per chunk).
DEFAULT_CHUNK = 2048


@functools.lru_cache(maxsize=4)
def system_specs(system: str) -> dict[str, Spec]:
    """Every spec of the shipped ``specs/frarl/<system>.mtl``, by name (parsed once)."""
    return load_all(shipped_spec(f"frarl/{system}.mtl"))


def evaluate(
    policy: Any,
    scenarios: ScenarioSet,
    *,
    system: str,
    name: str | None = None,
    specs: bool | Mapping[str, Spec] = True,
    chunk: int = DEFAULT_CHUNK,
    params: CarFollowingParams = DEFAULT_PARAMS,
) -> EvaluationMetrics:
    """Evaluate ``policy`` deterministically on every scenario (one episode each).

    Args:
        policy: An SB3 model (``predict`` is called with ``deterministic=True``) or a callable
            ``obs (B, 5) float32 -> actions (B, 1)`` in [-1, 1].
        scenarios: The scenario set (give fixed initial gaps for comparable results; NaN gaps
            are sampled from seed 0).
        system: ``ba`` or ``acc`` (reward and specs).
        name: Label of the scenario set in the metrics (default: ``scenarios.name``).
        specs: True: monitor the system's shipped specs; False: skip robustness (faster, no
            traces recorded); or a mapping name -> Spec.
        chunk: Scenarios per recorded chunk when monitoring specs.
        params: World constants (e.g. ``CarFollowingParams(standstill="hold")``).

    Returns:
        The metrics of :mod:`frarl.car_following.evaluation.metrics`.
    """
    act = deterministic_policy(policy)
    label = name or scenarios.name
    # Draw open gaps once for the whole set: chunked rollouts would each re-draw from seed 0.
    scenarios = scenarios.fix_gaps(0)
    if specs is False:
        res = rollout(system, act, scenarios, params=params)
        return summarize_episodes(
            label, res.outcomes, res.returns, res.safe_distance_violations, res.steps
        )
    monitors = system_specs(system) if specs is True else dict(specs)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("o", "r", "v", "n")}
    rho: dict[str, list[np.ndarray]] = {k: [] for k in monitors}
    for start in range(0, len(scenarios), chunk):
        res = rollout(system, act, scenarios[start : start + chunk], record=True, params=params)
        parts["o"].append(res.outcomes)
        parts["r"].append(res.returns)
        parts["v"].append(res.safe_distance_violations)
        parts["n"].append(res.steps)
        assert res.trace is not None
        for spec_name, spec in monitors.items():
            rho[spec_name].append(np.asarray(spec.robustness(res.trace), dtype=np.float64))
    o, r, v, n = (np.concatenate(parts[k]) for k in ("o", "r", "v", "n"))
    return summarize_episodes(label, o, r, v, n, {k: np.concatenate(x) for k, x in rho.items()})
