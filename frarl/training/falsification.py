"""The FRARL adversary (Algorithm 1): falsify the current policy, train on the counterexamples.

After the warm-up (``t > t_f``) and then every ``every_iterations`` PPO iterations, the current
*deterministic* policy and the environment form the black-box system Sigma (paper, section
"Falsification-Based RARL"): x0 = the leader's initial gap and velocity, u = the leader's
acceleration as control points. A falsifier from ``mtlfalsify`` (cross-entropy by default)
minimises the robustness of the safety spec (eq. 9) over that space (eq. 7); each run stops at
its first falsifying round, and runs with fresh seeds continue until ``n_scenarios``
counterexamples are collected or ``max_runs`` runs are spent. Every candidate of every
simulated population is recorded, so one run may contribute several counterexamples.

The counterexamples are re-simulated through the same rollout the environment uses, and only
those whose robustness is still < 0 enter the pool (so the pool never holds a scenario the
environment's start rule or clipping made safe). The training env then draws each new episode
from the pool with probability ``mixing_ratio`` (``E <- E(x0, u)``), else from the dataset.
Each round appends a row to ``falsification_log.csv`` (simulations, found, wall time, min
robustness) and logs ``falsifier/*`` keys.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from frarl.envs.rollout import rollout
from frarl.scenarios.adversarial import ScenarioPool
from frarl.scenarios.base import MixtureSource, ScenarioSet
from frarl.training.checkpoint import TrainingState, load_pool
from frarl.training.config import TrainConfig
from frarl.training.envs import (
    candidates_to_scenarios,
    closed_loop_system,
    search_space,
    set_scenario_source,
    spec_for,
)
from frarl.training.logs import append_row
from frarl.training.run_folder import RunFolder
from mtlfalsify.falsify.run import falsify


class _Recorder:
    """Wraps a System and a spec to keep every simulated candidate with robustness < 0."""

    def __init__(self, system: Any, spec: Any) -> None:
        self.system, self.spec = system, spec
        self.found: list[tuple[float, dict[str, np.ndarray], dict[str, np.ndarray]]] = []
        self._last: tuple[dict, dict] | None = None

    def simulate(self, x0: dict, inputs: dict, times: np.ndarray) -> Any:
        """Simulate through the wrapped system and remember the batch's parameters."""
        self._last = (x0, inputs)
        return self.system.simulate(x0, inputs, times)

    def robustness(self, trace: Any) -> np.ndarray:
        """The wrapped spec's robustness; falsifying candidates are recorded."""
        rho = np.asarray(self.spec.robustness(trace), dtype=np.float64).reshape(-1)
        assert self._last is not None
        x0, inputs = self._last
        for i in np.flatnonzero(rho < 0):
            self.found.append(
                (
                    float(rho[i]),
                    {k: np.asarray(v)[i] for k, v in x0.items()},
                    {k: np.asarray(v)[i] for k, v in inputs.items()},
                )
            )
        return rho


def falsify_policy(
    policy: Any, cfg: TrainConfig, *, n_scenarios: int, seed: int
) -> tuple[ScenarioSet | None, dict[str, Any]]:
    """Collect up to ``n_scenarios`` counterexamples of the deterministic ``policy``.

    Returns:
        The verified counterexamples as a ScenarioSet (None if none was found) and a cost
        record: runs, simulations, wall time, candidates found, verified, min robustness.
    """
    f = cfg.falsification
    started = time.perf_counter()
    system = closed_loop_system(policy, cfg.system)
    space = search_space(f)
    spec = spec_for(cfg)
    recorder = _Recorder(system, spec)
    simulations = runs = 0
    best = math.inf
    while runs < f.max_runs and len(recorder.found) < n_scenarios:
        result = falsify(
            recorder, recorder, space, method=f.method, budget=f.budget, seed=seed + runs
        )
        runs += 1
        simulations += result.simulations
        best = min(best, result.robustness)
    found = sorted(recorder.found, key=lambda item: item[0])[:n_scenarios]
    scenarios = None
    verified = 0
    if found:
        candidates = candidates_to_scenarios(
            {k: np.stack([c[1][k] for c in found]) for k in found[0][1]},
            {k: np.stack([c[2][k] for c in found]) for k in found[0][2]},
        )
        replay = rollout(cfg.system, system.policy, candidates, record=True)
        assert replay.trace is not None
        keep = np.flatnonzero(np.asarray(spec.robustness(replay.trace)) < 0)
        verified = int(keep.size)
        scenarios = candidates[keep] if keep.size else None
    cost = {
        "runs": runs,
        "simulations": simulations,
        "found": len(found),
        "verified": verified,
        "min_robustness": best,
        "wall_time_s": time.perf_counter() - started,
    }
    return scenarios, cost


class FalsificationAdversary:
    """Algorithm 1's falsification step and the pool of falsified scenarios it feeds.

    Args:
        cfg: The run config (``falsification`` section, ``warmup_steps``, ``system``).
        env: The training VecEnv whose scenario source it controls.
        train_set: The dataset's training split (the non-adversarial source).
        run: The run folder (for ``falsification_log.csv``).
    """

    def __init__(self, cfg: TrainConfig, env: Any, train_set: ScenarioSet, run: RunFolder) -> None:
        self.cfg, self.env, self.train_set, self.run = cfg, env, train_set, run
        self.pool = ScenarioPool(cfg.falsification.pool_size)
        self.warmup_iterations = cfg.adversary_start_iteration

    def generators(self) -> dict[str, np.random.Generator]:
        """No own random state: falsifier seeds derive from the round number."""
        return {}

    def due(self, step: int) -> bool:
        """Whether a falsification round is due at iteration boundary ``step``."""
        iteration = step // self.cfg.rollout_steps
        since = iteration - self.warmup_iterations
        return step > 0 and since >= 0 and since % self.cfg.falsification.every_iterations == 0

    def on_boundary(self, model: Any, state: TrainingState) -> None:
        """Run a falsification round if due; refresh the env's scenario source."""
        step = model.num_timesteps
        if not self.due(step):
            return
        f = self.cfg.falsification
        scenarios, cost = falsify_policy(
            model,
            self.cfg,
            n_scenarios=f.n_scenarios,
            seed=f.seed + 1000 * state.falsification_rounds,
        )
        state.falsification_rounds += 1
        if scenarios is not None:
            self.pool.add(scenarios)
        self._apply_source()
        append_row(
            self.run.falsification_log,
            {"step": step, "round": state.falsification_rounds, "pool": len(self.pool), **cost},
        )
        for key, value in cost.items():
            model.logger.record(f"falsifier/{key}", value)
        model.logger.record("falsifier/pool_size", len(self.pool))

    def _apply_source(self) -> None:
        """Point the env at the mixture of dataset and pool (dataset only while empty)."""
        ratio = self.cfg.falsification.mixing_ratio
        if len(self.pool) == 0 or ratio == 0.0:
            set_scenario_source(self.env, self.train_set)
        elif ratio == 1.0:
            set_scenario_source(self.env, self.pool)
        else:
            set_scenario_source(
                self.env, MixtureSource([self.train_set, self.pool], [1.0 - ratio, ratio])
            )

    def pool_scenarios(self) -> ScenarioSet | None:
        """The pooled scenarios (for checkpoints), or None while the pool is empty."""
        return self.pool.scenarios if len(self.pool) else None

    def load(self, folder: Path) -> None:
        """Restore the pool from a checkpoint and re-point the env at it."""
        pooled = load_pool(folder)
        if pooled is not None:
            self.pool.add(pooled)
        self._apply_source()

    def save_pool(self) -> None:
        """Write the current pool to ``falsified_pool.npz`` in the run folder."""
        if len(self.pool):
            self.pool.scenarios.save(self.run.pool)
