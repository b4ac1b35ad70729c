"""``falsify()``: the ask -> decode -> simulate -> monitor -> tell loop of eq. (7).

>>> import numpy as np
>>> from mtlfalsify import Trace
>>> from mtlfalsify.falsify import InputSignal, SearchSpace, falsify
>>> class Gain:  # y(t) = k * u(t); the spec G (y < 0.9) fails when k u(t) >= 0.9
...     def simulate(self, x0, inputs, times):
...         return Trace(times, {"y": x0["k"][:, None] * inputs["u"]})
>>> class Spec:  # stands in for mtlfalsify.parse("G (y < 0.9)")
...     signals = frozenset({"y"})
...     def robustness(self, trace):
...         return (0.9 - trace["y"]).min(axis=1)
>>> space = SearchSpace({"k": (0.0, 1.0)}, {"u": InputSignal((0, 1), 3, "linear")},
...                     horizon=1.0, dt=0.5)
>>> result = falsify(Gain(), Spec(), space, method="uniform", budget=500, seed=1)
>>> result.falsified, result.robustness < 0
(True, True)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, overload

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import FalsificationResult, Falsifier, FloatArray, RoundRecord, Seed
from mtlfalsify.falsify.candidates import RoundCallback, RoundCandidates
from mtlfalsify.falsify.corners import check_corner_count, corner_points, default_corner_count
from mtlfalsify.falsify.registry import make_falsifier
from mtlfalsify.falsify.space import SearchSpace
from mtlfalsify.falsify.system import System
from mtlfalsify.trace import Trace

#: ``progress(simulations_so_far, best_robustness)`` is called after every round.
ProgressCallback = Callable[[int, float], None]


class RobustnessSpec(Protocol):
    """What ``falsify`` needs of a spec: :class:`mtlfalsify.spec.Spec` or a stand-in."""

    def robustness(self, trace: Trace) -> Any:
        """rho(phi, 0) per trace of a batch, shape ``(B,)``."""
        ...


def prepare_falsifier(
    system: System,
    spec: Any,
    space: SearchSpace,
    method: str | Falsifier = "cross-entropy",
    seed: Seed = 0,
    options: Mapping[str, Any] | None = None,
) -> Falsifier:
    """The falsifier of a :func:`falsify` run, reset and bound, before any simulation.

    Constructs ``method`` with ``options`` (or takes the instance), resets it to ``space``'s
    dimension and ``seed`` (which checks its options' ranges) and, for a falsifier that uses
    the system itself (``bind``: ``gradient``), hands it ``system``, ``spec`` and ``space``
    (which checks that the system is differentiable). :func:`falsify` starts every run with
    it; a caller that falsifies later (FRARL's training rounds) calls it up front so that a bad
    name, option or system fails at once.

    Raises:
        UnknownNameError: Unknown falsifier name.
        ConfigError: A negative integer seed, options given with an instance, a bad option,
            or a system the falsifier cannot use.
    """
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed}")  # as numpy's
    if isinstance(method, Falsifier):
        if options:
            raise ConfigError("options apply to a falsifier given by name, not to an instance")
        falsifier = method
    else:
        falsifier = make_falsifier(method, dict(options or {}), seed=seed)
    falsifier.reset(space.dim, seed)
    bind = getattr(falsifier, "bind", None)
    if callable(bind):  # falsifiers that use the system itself (gradient) receive it here
        bind(system, spec, space)
    return falsifier


# without runs one result, with runs a list of them (the type checker tells the two apart)
@overload
def falsify(
    system: System,
    spec: RobustnessSpec,
    space: SearchSpace,
    method: str | Falsifier = ...,
    budget: int = ...,
    seed: Seed = ...,
    options: Mapping[str, Any] | None = ...,
    progress: ProgressCallback | None = ...,
    *,
    stop_on_falsification: bool = ...,
    on_round: RoundCallback | None = ...,
    max_time: float | None = ...,
    runs: None = ...,
    corners: int | None = ...,
) -> FalsificationResult: ...


@overload
def falsify(
    system: System,
    spec: RobustnessSpec,
    space: SearchSpace,
    method: str | Falsifier = ...,
    budget: int = ...,
    seed: Seed = ...,
    options: Mapping[str, Any] | None = ...,
    progress: ProgressCallback | None = ...,
    *,
    stop_on_falsification: bool = ...,
    on_round: RoundCallback | None = ...,
    max_time: float | None = ...,
    runs: int,
    corners: int | None = ...,
) -> list[FalsificationResult]: ...


def falsify(
    system: System,
    spec: RobustnessSpec,
    space: SearchSpace,
    method: str | Falsifier = "cross-entropy",
    budget: int = 1000,
    seed: Seed = 0,
    options: Mapping[str, Any] | None = None,
    progress: ProgressCallback | None = None,
    *,
    stop_on_falsification: bool = True,
    on_round: RoundCallback | None = None,
    max_time: float | None = None,
    runs: int | None = None,
    corners: int | None = None,
) -> FalsificationResult | list[FalsificationResult]:
    """Search ``space`` for an initial state and input that minimise ``spec``'s robustness.

    Solves ``min_{x0, u} rho(phi, y(x0, u), 0)`` (the paper's eq. (7)) by black-box search:
    each round the falsifier proposes a batch of unit-box points, they are decoded by
    ``space``, simulated in one ``system.simulate`` call and monitored, and their robustness
    is told back. The first round is the corner phase
    (:mod:`~mtlfalsify.falsify.corners`): the box's signal corners, faces and random vertices,
    simulated before the falsifier's first proposal, counted in the budget and not told to the
    falsifier. The run stops after ``budget`` simulations, after the round during which
    ``max_time`` seconds of wall time have passed, or at the first round with a robustness < 0
    when ``stop_on_falsification``.

    Args:
        system: The batched :class:`~mtlfalsify.falsify.system.System`.
        spec: Anything with ``robustness(trace) -> (B,)``, e.g. a :class:`mtlfalsify.Spec`.
        space: The search space.
        method: A registered falsifier name, or a :class:`Falsifier` instance.
        budget: Maximum number of simulations.
        seed: Seed of the falsifier (with ``method`` an instance: overrides its own seed).
        options: Constructor options of a named falsifier.
        progress: Called as ``progress(simulations, best_robustness)`` after each round.
        stop_on_falsification: Stop at the first falsifying round (else spend the budget
            minimising robustness further).
        on_round: Called after each round with *every* candidate of the round (points,
            decoded x0 and inputs, robustness) as a
            :class:`~mtlfalsify.falsify.candidates.RoundCandidates`; e.g. a
            :class:`~mtlfalsify.falsify.candidates.CandidateLog`.
        max_time: A wall-time budget in seconds beside ``budget`` (checked after each round,
            so a run may overshoot it by one round); None: no limit.
        runs: None for one run; an integer ``n`` for ``n`` independent runs with the seeds
            ``seed, seed + 1, ...`` (``seed`` must be an int), returned as a list.
        corners: Length of the corner phase (at most ``budget`` of it is simulated); None:
            :func:`~mtlfalsify.falsify.corners.default_corner_count` (``2^m`` signal corners
            for ``m`` inputs and initial states, ``2 m`` faces, ``2^m`` random vertices) cut
            to half the budget, or none for a falsifier whose ``corners_by_default`` is false
            (``gradient``, whose warm-up is its own sampling phase); 0: none, the falsifier
            proposes from the start.

    Returns:
        The :class:`FalsificationResult` (a list of ``runs`` of them with ``runs``);
        ``falsified`` iff its robustness is < 0.

    Raises:
        ConfigError: Bad budget, options, or a system/spec that returns bad shapes.
        UnknownNameError: Unknown falsifier name.
    """
    if runs is not None:
        if not isinstance(runs, (int, np.integer)) or runs < 1:
            raise ConfigError(f"runs must be a positive integer, got {runs!r}")
        if not isinstance(seed, (int, np.integer)):
            raise ConfigError("runs= needs an integer seed (run i uses seed + i)")
        return [
            falsify(
                system,
                spec,
                space,
                method,
                budget,
                int(seed) + i,
                options,
                progress,
                stop_on_falsification=stop_on_falsification,
                on_round=on_round,
                max_time=max_time,
                corners=corners,
            )
            for i in range(runs)
        ]
    if not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ConfigError(f"budget must be a positive number of simulations, got {budget!r}")
    if max_time is not None and not (isinstance(max_time, (int, float)) and max_time > 0):
        raise ConfigError(f"max_time must be a positive number of seconds, got {max_time!r}")
    if corners is not None:
        check_corner_count(corners)
    start = time.perf_counter()
    falsifier = prepare_falsifier(system, spec, space, method, seed, options)
    if corners is None:  # by default the phase leaves the falsifier at least half the budget
        default = min(default_corner_count(space), int(budget) // 2)
        corners = default if falsifier.corners_by_default else 0
    phase = corner_points(space, min(corners, int(budget)), seed)
    simulation_time = robustness_time = 0.0
    best_rho, best_point, best_trace = math.inf, None, None
    first_falsifying: int | None = None
    history: list[RoundRecord] = []
    used = 0
    while used < budget:
        in_phase = used == 0 and len(phase) > 0
        points = phase if in_phase else falsifier.ask(min(falsifier.batch_size, budget - used))
        x0, inputs = space.decode(points)
        tick = time.perf_counter()
        traces = system.simulate(x0, inputs, space.times)
        tock = time.perf_counter()
        rho = _robustness(spec, traces, len(points))
        switches = None if in_phase else _atom_switches(falsifier, spec, traces, len(points))
        simulation_time += tock - tick
        robustness_time += time.perf_counter() - tock
        if switches is not None:
            falsifier.tell_with_switches(points, rho, switches)
        elif not in_phase:
            falsifier.tell(points, rho)
        i = int(np.argmin(rho))
        if best_point is None or rho[i] < best_rho:
            best_rho, best_point = float(rho[i]), points[i].copy()
            best_trace = _with_inputs(traces.select(i) if traces.is_batched else traces, inputs, i)
        negative = np.flatnonzero(rho < 0)
        if first_falsifying is None and negative.size:
            first_falsifying = used + int(negative[0]) + 1
        used += len(points)
        # one reading for the record and the max_time check: the last round recorded is the
        # one that passed max_time (two readings could fall on both sides of it)
        elapsed = time.perf_counter() - start
        history.append(RoundRecord(len(history) + 1, used, float(rho[i]), best_rho, elapsed))
        if progress is not None:
            progress(used, best_rho)
        if on_round is not None:
            on_round(RoundCandidates(len(history), points, dict(x0), dict(inputs), rho))
        if stop_on_falsification and first_falsifying is not None:
            break
        if max_time is not None and elapsed >= max_time:
            break
    wall = time.perf_counter() - start
    assert best_point is not None  # budget >= 1: a round ran
    assert best_trace is not None
    x0_best, controls = space.decode_controls(best_point)
    return FalsificationResult(
        falsified=best_rho < 0,
        robustness=best_rho,
        point=best_point,
        x0={name: float(v[0]) for name, v in x0_best.items()},
        controls={
            name: {"times": t[0].tolist(), "values": v[0].tolist()}
            for name, (t, v) in controls.items()
        },
        trace=best_trace,
        simulations=used,
        simulations_to_falsification=first_falsifying,
        history=tuple(history),
        wall_time=wall,
        simulation_time=simulation_time,
        robustness_time=robustness_time,
        falsifier_time=max(wall - simulation_time - robustness_time, 0.0),
        method=falsifier.name,
        options=falsifier.get_params(),
        seed=seed if isinstance(seed, int) else None,
        spec_name=str(getattr(spec, "name", "")),
        spec_text=str(getattr(spec, "text", "")),
        input_names=tuple(space.inputs),
        corners=len(phase),
    )


def _robustness(spec: RobustnessSpec, traces: Trace, n: int) -> FloatArray:
    """``spec.robustness`` as a checked ``(n,)`` float array with no NaN."""
    if not isinstance(traces, Trace):
        raise ConfigError(f"System.simulate must return a Trace, got {type(traces).__name__}")
    if traces.batch_size not in (n, None if n == 1 else n):
        raise ConfigError(f"System.simulate returned a batch of {traces.batch_size}; expected {n}")
    rho = np.asarray(spec.robustness(traces), dtype=np.float64).reshape(-1)
    if rho.size != n:
        raise ConfigError(f"spec.robustness returned {rho.size} values for {n} traces")
    if np.isnan(rho).any():
        raise ConfigError("spec.robustness returned NaN")
    return rho


def _atom_switches(
    falsifier: Falsifier, spec: RobustnessSpec, traces: Trace, n: int
) -> FloatArray | None:
    """Each trace's atom truth changes, for a falsifier that ranks ties by them, else None.

    None too for a spec without ``atom_switches`` (a stand-in that gives robustness only).
    """
    count = getattr(spec, "atom_switches", None)
    if not falsifier.uses_atom_switches or not callable(count):
        return None
    switches = np.asarray(count(traces), dtype=np.float64).reshape(-1)
    if switches.size != n:
        raise ConfigError(f"spec.atom_switches returned {switches.size} values for {n} traces")
    return switches


def _with_inputs(trace: Trace, inputs: Mapping[str, FloatArray], i: int) -> Trace:
    """Add the inputs of candidate ``i`` the system did not echo, so a saved trace is complete."""
    missing = {name: values[i] for name, values in inputs.items() if name not in trace.names}
    if not missing:
        return trace
    return Trace(trace.times, {**trace, **missing}, path=trace.path)
