"""Counterexamples of a policy: collected from falsification runs, verified, pooled.

For a model trained with the Python API, :func:`falsify_policy` runs one falsifier against it
and :func:`evaluate_policy` measures it on random scenarios of a search space, both in the
closed loop FRARL falsifies in training (:func:`frarl.gym_loop.model_closed_loop`: the
training env's observation wrappers, a recurrent policy's state).

:func:`find_counterexamples` is one FRARL falsification round (Algorithm 1): falsifier runs
with fresh seeds, each stopping at its first falsifying round, until ``n`` falsifying
candidates are recorded (every candidate of every simulated population counts, through
mtlfalsify's ``on_round`` hook) or ``max_runs`` runs are spent. The ``n`` lowest are
re-simulated as one batch and only those whose robustness is still < 0 are returned.
:class:`CounterexamplePool` keeps the most recent ones for the training envs.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from frarl.scenario_env import pool_size
from mtlfalsify.atomic import write_with
from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.candidates import CandidateLog, RoundCandidates
from mtlfalsify.falsify.run import falsify
from mtlfalsify.falsify.space import SearchSpace


def find_counterexamples(
    system: Any, spec: Any, space: SearchSpace, **kwargs: Any
) -> tuple[dict[str, np.ndarray] | None, dict[str, Any]]:
    """Collect up to ``n`` verified counterexamples of ``system`` (one FRARL round).

    :func:`collect_counterexamples` without the robustness values (same arguments).
    """
    found, _, cost = collect_counterexamples(system, spec, space, **kwargs)
    return found, cost


def collect_counterexamples(
    system: Any,
    spec: Any,
    space: SearchSpace,
    *,
    n: int,
    method: str = "cross-entropy",
    budget: int = 500,
    max_runs: int = 20,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    corners: int | None = None,
) -> tuple[dict[str, np.ndarray] | None, np.ndarray, dict[str, Any]]:
    """Collect up to ``n`` verified, distinct counterexamples of ``system`` (one FRARL round).

    Run r uses seed ``seed + r``. Only the first run has mtlfalsify's corner phase (``corners``
    long, None: its default): the phase's signal corners and faces are the same for every
    seed, so later runs would only collect copies of them. A candidate proposed twice (the
    same unit-box point) counts once.

    Returns:
        The counterexamples as a batched pool (x0 names -> ``(N,)``, input names ->
        ``(N, T)``), None if none survived; their replayed robustness ``(N,)``; and a cost
        record: runs, simulations, found, verified, min_robustness (over the runs' best),
        wall_time_s.
    """
    started = time.perf_counter()
    log = CandidateLog()
    runs = simulations = 0
    best = math.inf
    found = None
    while runs < max_runs and (0 if found is None else len(found)) < n:
        result = falsify(
            system, spec, space, method=method, budget=budget, seed=seed + runs,
            options=options, on_round=log, corners=corners if runs == 0 else 0,
        )  # fmt: skip
        runs += 1
        simulations += result.simulations
        best = min(best, result.robustness)
        found = _distinct(log.falsifying())
    pool, n_found, verified = None, 0, 0
    robustness = np.empty(0)
    if found is not None:
        chosen = found.select(np.argsort(found.robustness, kind="stable")[:n])
        n_found = len(chosen)
        replay = system.simulate(chosen.x0, chosen.inputs, space.times)
        replayed = np.asarray(spec.robustness(replay), dtype=np.float64).reshape(-1)
        keep = np.flatnonzero(replayed < 0)
        verified = int(keep.size)
        if keep.size:
            kept = chosen.select(keep)
            pool = {**kept.x0, **kept.inputs}
            robustness = replayed[keep]
    cost = {
        "runs": runs,
        "simulations": simulations,
        "found": n_found,
        "verified": verified,
        "min_robustness": best,
        "wall_time_s": time.perf_counter() - started,
    }
    return pool, robustness, cost


def _distinct(found: RoundCandidates | None) -> RoundCandidates | None:
    """``found`` without repeated unit-box points (the first of each kept, in order)."""
    if found is None:
        return None
    _, first = np.unique(found.points, axis=0, return_index=True)
    return found.select(np.sort(first))


def _problem(
    model: Any,
    env: Any,
    spec: Any,
    space: Any,
    env_fn: Any,
    spec_name: str | None,
    check: bool,
) -> tuple[Any, Any, SearchSpace]:
    """The closed loop, spec and single search space of a trained ``model`` on ``env``."""
    from frarl.callback import load_spec, search_spaces
    from frarl.env_checker import check_scenario_env
    from frarl.gym_loop import as_vec_env, model_closed_loop, torch_threads

    spaces = search_spaces(space)
    if len(spaces) != 1:
        raise ConfigError(f"give one search space, got {len(spaces)} (call once for each)")
    spec = load_spec(spec, spec_name)
    venv, make_env = as_vec_env(env, env_fn)
    if check:
        with torch_threads():
            check_scenario_env(venv, spaces, spec, model=model, env_fn=make_env)
    return model_closed_loop(model, venv, make_env), spec, spaces[0]


def evaluate_policy(
    model: Any,
    env: Any,
    spec: Any,
    space: Any,
    n: int = 100,
    *,
    seed: int = 0,
    env_fn: Any = None,
    spec_name: str | None = None,
    check: bool = True,
) -> dict[str, Any]:
    """The deterministic policy of ``model`` on ``n`` random scenarios of ``space``.

    Implements the test-set measurement of a user-env run (``frarl evaluate``): ``n`` points
    drawn uniformly from the unit box of ``space`` with ``seed`` (the same set on every call),
    each simulated over the space's horizon in the closed loop of ``model`` with ``env``'s
    world and scored with the spec's robustness (eq. 3; < 0 is a violation).

    Args:
        model: A trained SB3 model (or a batched callable ``obs -> actions``).
        env: The training envs (an SB3 VecEnv, wrappers included: ``VecNormalize``'s
            statistics apply), one scenario env, or a registered env id.
        spec: A :class:`mtlfalsify.Spec` or a ``.mtl`` path.
        space: A search space, or its config mapping (``initial``, ``inputs``, ``horizon``,
            ``dt``).
        n: Scenarios.
        seed: Draws the scenarios.
        env_fn: Builds one scenario env for the closed loop (as for :class:`FrarlCallback`).
        spec_name: The spec inside the file when ``spec`` is a path.
        check: Run :func:`frarl.check_scenario_env` first.

    Returns:
        n_episodes, spec, violation_rate, the robustness' mean, median and min, and
        mean_return (the env's rewards summed over the horizon; NaN where the closed loop
        does not count them).

    Raises:
        ConfigError: On a bad setup (``ScenarioEnvError`` from the check) or ``n < 1``.
    """
    from frarl.gym_loop import torch_threads

    if n < 1:
        raise ConfigError(f"n must be >= 1 scenarios, got {n}")
    system, spec, one = _problem(model, env, spec, space, env_fn, spec_name, check)
    x0, inputs = one.decode(np.random.default_rng(seed).random((n, one.dim)))
    with torch_threads():
        trace = system.simulate(x0, inputs, one.times)
    rho = np.asarray(spec.robustness(trace), dtype=np.float64)
    returns = getattr(system, "returns", None)
    return {
        "n_episodes": int(n),
        "spec": getattr(spec, "name", ""),
        "violation_rate": float(np.mean(rho < 0)),
        "mean_robustness": float(np.mean(rho)),
        "median_robustness": float(np.median(rho)),
        "min_robustness": float(np.min(rho)),
        "mean_return": float(np.mean(returns)) if returns is not None else math.nan,
    }


def falsify_policy(
    model: Any,
    env: Any,
    spec: Any,
    space: Any,
    method: str = "cross-entropy",
    budget: int = 500,
    *,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    env_fn: Any = None,
    spec_name: str | None = None,
    check: bool = True,
    **falsify_kwargs: Any,
) -> Any:
    """Falsify the deterministic policy of ``model``: one run of an mtlfalsify falsifier.

    Implements eq. (7) of the paper for a trained policy, ``min_{x0, u} rho(phi, y(x0, u))``
    over ``space``, by :func:`mtlfalsify.falsify.falsify` on the closed loop FRARL falsifies
    in training (``env`` and the arguments as for :func:`evaluate_policy`).

    Args:
        model: A trained SB3 model (or a batched callable ``obs -> actions``).
        env: The training envs (VecEnv), one scenario env, or a registered env id.
        spec: A :class:`mtlfalsify.Spec` or a ``.mtl`` path.
        space: A search space, or its config mapping.
        method: A registered falsifier name (``mtlfalsify falsify --list-methods``).
        budget: Simulations at most.
        seed: The falsifier's seed.
        options: The falsifier's options.
        env_fn: Builds one scenario env for the closed loop.
        spec_name: The spec inside the file when ``spec`` is a path.
        check: Run :func:`frarl.check_scenario_env` first.
        **falsify_kwargs: Passed on to ``falsify`` (``stop_on_falsification``, ``max_time``).

    Returns:
        The :class:`mtlfalsify.falsify.FalsificationResult` (``falsified``, ``robustness``,
        the counterexample's ``x0``, ``controls`` and ``trace``).
    """
    from frarl.gym_loop import torch_threads

    system, spec, one = _problem(model, env, spec, space, env_fn, spec_name, check)
    with torch_threads():
        return falsify(
            system, spec, one, method=method, budget=budget, seed=seed, options=options,
            **falsify_kwargs,
        )  # fmt: skip


#: The key under which :meth:`CounterexamplePool.save` stores the robustness values.
ROBUSTNESS_KEY = "__robustness__"


class CounterexamplePool:
    """A bounded first-in-first-out pool of batched scenarios (name -> ``(N,)``/``(N, T)``).

    Each scenario keeps its robustness (NaN where not given), for prioritised replay
    (:mod:`frarl.replay`).

    Args:
        capacity: Most recent scenarios kept (the oldest are dropped first).
    """

    def __init__(self, capacity: int = 10) -> None:
        if capacity < 1:
            raise ConfigError(f"pool capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.arrays: dict[str, np.ndarray] | None = None
        self.robustness = np.empty(0)

    def __len__(self) -> int:
        return 0 if self.arrays is None else pool_size(self.arrays)

    def add(self, scenarios: dict[str, np.ndarray], robustness: Any = None) -> None:
        """Append batched scenarios (same names as the pool), dropping the oldest.

        ``robustness`` (one value per scenario) defaults to NaN.
        """
        if self.arrays is not None and set(scenarios) != set(self.arrays):
            raise ConfigError(f"pool holds {sorted(self.arrays)}, got {sorted(scenarios)}")
        joined = (
            {k: np.asarray(v) for k, v in scenarios.items()}
            if self.arrays is None
            else {k: np.concatenate([self.arrays[k], scenarios[k]]) for k in self.arrays}
        )
        added = pool_size(joined) - len(self)
        values = np.full(added, np.nan) if robustness is None else np.asarray(robustness, float)
        if values.shape != (added,):
            raise ConfigError(f"robustness needs {added} values, got shape {values.shape}")
        scores = np.concatenate([self.robustness, values])
        start = max(0, pool_size(joined) - self.capacity)
        self.arrays = {k: v[start:] for k, v in joined.items()}
        self.robustness = scores[start:]

    def save(self, path: str | Path) -> None:
        """Write the pool to an ``.npz`` file (read back with :meth:`load`)."""
        # Any: np.savez's stub types its **kwds beside its allow_pickle: bool keyword
        arrays: dict[str, Any] = (
            {**self.arrays, ROBUSTNESS_KEY: self.robustness} if self.arrays else {}
        )
        write_with(Path(path), lambda temporary: np.savez(temporary, **arrays), overwrite=True)

    @classmethod
    def load(cls, path: str | Path, capacity: int) -> CounterexamplePool:
        """Read a pool written by :meth:`save`."""
        pool = cls(capacity)
        with np.load(path) as data:
            names = [k for k in data.files if k != ROBUSTNESS_KEY]
            if names:
                scores = data[ROBUSTNESS_KEY] if ROBUSTNESS_KEY in data.files else None
                pool.add({k: data[k] for k in names}, scores)
        return pool
