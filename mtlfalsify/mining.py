"""Parameter mining: the tightest parameter values that every trace of a set satisfies.

A parametric spec declares ``param p in [lo, hi]`` and uses ``p`` in thresholds
(``x <= p``, ``gap >= 2 * p``) or time bounds (``F[0, p]``, ``G[p, 10]``). Mining answers
*what is the tightest p such that every trace satisfies phi[p := v]*, in the spirit of
Breach's parameter synthesis, with the verdict of ``mtlfalsify check`` (the Boolean
semantics at the first sample, docs/semantics.md): ``p`` satisfies the traces iff
``check`` reports every trace satisfied with ``p`` substituted. Where robustness is non-zero
this is ``rho >= 0``; at ``rho = 0`` the comparison decides, so ``G (x <= p)`` is satisfied
at ``p = max x`` and ``G (x < p)`` only above it.

**Direction.** :func:`~mtlfalsify.syntax.params.polarities` derives from the formula's
structure the sign of the monotonicity of robustness (and of the verdict) in ``p``: ``+1``
(non-decreasing) makes the satisfying set ``S = {v in [lo, hi] : every trace satisfies}``
an up-set ``[p*, hi]``, and the tightest value is its least element; ``-1`` makes it
``[lo, p*]``, and the tightest is the greatest. A parameter of mixed polarity is rejected
when the file is read.

**Exactness.** The verdict is monotone in ``p`` over the floats, not only over the reals
(IEEE rounding is monotone, so ``fl(2 * p)`` and ``fl(x - p)`` are monotone in ``p``), so:

* a threshold parameter is found by bisection over the *floats* of ``[lo, hi]`` ordered by
  value (their bit patterns, mapped to ordered integers): at most 64 verdicts, and the result
  is the tightest float -- it satisfies every trace and the adjacent float one ulp tighter
  violates one. ``tolerance`` stops earlier, once the bracket is that narrow (the reported
  value still satisfies every trace, and the value ``tolerance`` tighter violates one);
* a time-bound parameter that is a whole bound (``[0, p]``, ``[p, 10]``) changes the verdict
  only where a window's end crosses a sample: at a sample-time difference ``t_j - t_i``
  (within the engines' 1e-9 window tolerance). Mining collects those differences in
  ``[lo, hi]`` (rounded to 10 decimals, so ``0.30000000000000004`` reads ``0.3``; plus
  ``lo`` and ``hi``) and binary-searches that finite sorted set: the result is the tightest
  candidate, and the adjacent candidate violates. For ``F[0, p]`` (smallest ``p``) that is
  the exact tightest value; for ``G[0, p]`` (largest) every value below the violating
  candidate (less the 1e-9 tolerance) selects the same samples as the result and satisfies
  too. Above :data:`MAX_CANDIDATES` differences (long irregular traces) mining falls back to
  the float bisection;
* a parameter in both a threshold and a time bound, or in a bound expression such as
  ``2 * p``, takes the float bisection.

**Two parameters.** The satisfying set is monotone in both, so its boundary is a staircase,
the Pareto front of tightest pairs. Mining first finds, exactly, the two ends of the front in
the first parameter ``a`` (in declaration order): ``a_0``, the tightest ``a`` with the second
parameter ``b`` at its loose end, and ``a_1``, the tightest ``a`` with ``b`` at its tight
end. It samples ``grid`` values of ``a`` from ``a_0`` to ``a_1`` (evenly, or the sample-time
differences between them for a time bound) and for each finds the exactly tightest ``b`` as
above (each search bracketed by the previous result, which stays satisfying as ``a``
loosens); the front keeps the points whose ``b`` differs from the previous point's.
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import ConfigError, MissingDependencyError, SpecError, UnknownNameError
from mtlfalsify.syntax.params import (
    bound_positions,
    params_of,
    polarities,
    threshold_params,
)
from mtlfalsify.syntax.printer import format_number
from mtlfalsify.trace import Trace

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from mtlfalsify.spec import Spec

__all__ = [
    "MAX_CANDIDATES",
    "SCHEMA_VERSION",
    "MiningResult",
    "ParamInfo",
    "Tightest",
    "mine",
    "plot_front",
    "time_candidates",
]

#: Version of the JSON document of :meth:`MiningResult.to_json`.
SCHEMA_VERSION = 1
#: At most this many sample-time differences are collected for a time-bound parameter;
#: beyond, the float bisection is used instead.
MAX_CANDIDATES = 1_000_000
#: Sample-time differences are rounded to this many decimals (far below the 1e-9 tolerance).
_DECIMALS = 10
#: The engines' window tolerance (docs/semantics.md).
_WINDOW_TOLERANCE = 1e-9

Status = Literal["found", "all", "none"]


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ParamInfo:
    """A free parameter and how it is mined.

    Attributes:
        name: The parameter.
        lo: The lower end of its declared range.
        hi: The upper end.
        polarity: +1 when robustness is non-decreasing in it (the smallest satisfying value
            is the tightest), -1 when non-increasing (the largest).
        kind: ``"threshold"`` (in predicates only), ``"time"`` (in interval bounds only) or
            ``"mixed"``.
        method: ``"bisection"`` (over the floats) or ``"candidates"`` (over sample-time
            differences).
        bound: For ``"candidates"``, ``"lo"`` or ``"hi"``: the parameter is the whole lower
            (``[p, b]``) or upper (``[a, p]``) bound of every interval it occurs in.
    """

    name: str
    lo: float
    hi: float
    polarity: int
    kind: str
    method: str
    bound: str | None = None

    @property
    def gap_satisfies(self) -> bool:
        """Whether values between a candidate result and its violating neighbour satisfy.

        A window's upper bound ``[a, p]`` selects the same samples from a sample-time
        difference ``d`` up to the next one (less the 1e-9 tolerance), a lower bound
        ``[p, b]`` from the previous one to ``d``: when that stretch lies on the tighter side
        of the result (``G[0, p]``, largest; ``G[p, b]``, smallest), every value strictly
        between the result and its violating neighbour satisfies as the result does.
        """
        if self.bound == "hi":
            return self.polarity < 0
        return self.bound == "lo" and self.polarity > 0

    @property
    def direction(self) -> str:
        """``"smallest"`` or ``"largest"``: which satisfying value is the tightest."""
        return "smallest" if self.polarity > 0 else "largest"

    @property
    def tight_end(self) -> float:
        """The end of the range that is hardest to satisfy."""
        return self.lo if self.polarity > 0 else self.hi

    @property
    def loose_end(self) -> float:
        """The end of the range that is easiest to satisfy."""
        return self.hi if self.polarity > 0 else self.lo


@dataclass(frozen=True)
class Tightest:
    """The outcome of mining one parameter (the others held fixed).

    Attributes:
        status: ``"found"``: the tightest value lies inside the range; ``"all"``: even the
            tight end satisfies every trace (``value`` is that end); ``"none"``: not even
            the loose end does.
        value: The tightest value that every trace satisfies (None for ``"none"``).
        violating: For ``"found"``, the adjacent tighter value that was checked and fails
            (one float tighter, ``tolerance`` tighter, or the adjacent candidate); for
            ``"none"``, the loose end. None for ``"all"``.
        violated_by: The trace that ``violating`` violates (its path, or its index).
    """

    status: Status
    value: float | None
    violating: float | None = None
    violated_by: str | None = None


@dataclass(frozen=True)
class MiningResult:
    """What :func:`mine` found.

    Attributes:
        spec: The spec's name.
        path: Its file.
        formula: Its parametric formula in canonical text.
        until: The until/since variant.
        params: The free parameters, one or two, in declaration order.
        fixed: The parameters held at a value.
        traces: The traces' names, in order.
        tightest: For one free parameter, its outcome; None for two.
        front: For two, the Pareto-optimal pairs ``(a, b)``, from the tightest ``a`` to the
            loosest: each ``b`` is the tightest second value at that ``a``; None for one.
        grid: For two, every sampled ``a`` with its tightest ``b`` (None where no ``b``
            satisfies every trace).
        bound: The spec with the mined value bound, in canonical text (one parameter,
            ``"found"`` or ``"all"``), else None.
        evaluations: How many values were checked on the traces.
        tolerance: The bisection tolerance (None: exact).
    """

    spec: str
    path: str
    formula: str
    until: str
    params: tuple[ParamInfo, ...]
    fixed: Mapping[str, float]
    traces: tuple[str, ...]
    tightest: Tightest | None
    front: tuple[tuple[float, float], ...] | None
    grid: tuple[tuple[float, float | None], ...] | None
    bound: str | None
    evaluations: int
    tolerance: float | None

    @property
    def status(self) -> Status:
        """The outcome: ``"found"``, ``"all"`` or ``"none"``.

        For one parameter, :attr:`Tightest.status`; for two, ``"found"`` if the front has
        a point, else ``"none"``.
        """
        if self.tightest is not None:
            return self.tightest.status
        return "found" if self.front else "none"

    @property
    def exit_code(self) -> int:
        """0 when some value satisfies every trace, 1 when none does (the CLI's status)."""
        return 1 if self.status == "none" else 0

    def to_json(self) -> str:
        """The schema-1 JSON document (one line, strict JSON: every number is finite)."""
        document: dict[str, object] = {
            "schema_version": SCHEMA_VERSION,
            "spec": self.spec,
            "spec_file": self.path,
            "formula": self.formula,
            "until": self.until,
            "traces": list(self.traces),
            "params": [
                {
                    **dataclasses.asdict(p),
                    "direction": p.direction,
                    "gap_satisfies": p.gap_satisfies,
                }
                for p in self.params
            ],
            "fixed": dict(self.fixed),
            "status": self.status,
            "evaluations": self.evaluations,
            "tolerance": self.tolerance,
        }
        if self.tightest is not None:
            document.update(dataclasses.asdict(self.tightest))
            document["bound_formula"] = self.bound
        else:
            a, b = (p.name for p in self.params)
            document["front"] = [{a: x, b: y} for x, y in self.front or ()]
            document["grid"] = [{a: x, b: y} for x, y in self.grid or ()]
        return json.dumps(document, allow_nan=False)

    def to_text(self) -> str:
        """A short human report: the parameters, the answer and its certificate."""
        lines = [f"spec {self.spec} = {self.formula}   ({self.path})"]
        lines.append(f"traces: {', '.join(self.traces)}")
        if self.fixed:
            held = ", ".join(f"{k} = {format_number(v)}" for k, v in self.fixed.items())
            lines.append(f"fixed: {held}")
        for p in self.params:
            sense = "increases" if p.polarity > 0 else "decreases"
            how = (
                "binary search over sample-time differences"
                if p.method == "candidates"
                else "bisection over the floats"
                + ("" if self.tolerance is None else f" to {format_number(self.tolerance)}")
            )
            lines.append(
                f"parameter {p.name} in [{format_number(p.lo)}, {format_number(p.hi)}] "
                f"({p.kind}): robustness {sense} with {p.name}, so the {p.direction} "
                f"satisfying value is the tightest; {how}"
            )
        if self.tightest is not None:
            lines += _tightest_lines(self.params[0], self.tightest, self.bound)
        else:
            lines += self._front_lines()
        lines.append(f"{self.evaluations} value{'' if self.evaluations == 1 else 's'} checked")
        return "\n".join(lines)

    def _front_lines(self) -> list[str]:
        a, b = self.params
        if not self.front:
            return [
                f"no pair in [{format_number(a.lo)}, {format_number(a.hi)}] x "
                f"[{format_number(b.lo)}, {format_number(b.hi)}] satisfies every trace"
            ]
        rows = [(format_number(x), format_number(y)) for x, y in self.front]
        width = max(len(a.name), *(len(x) for x, _ in rows))
        grid = self.grid or ()
        lines = [
            f"Pareto front of tightest ({a.name}, {b.name}): {len(grid)} values of {a.name} "
            f"from {format_number(grid[0][0])} to {format_number(grid[-1][0])}, "
            f"the tightest {b.name} for each:",
            f"  {a.name:>{width}}  {b.name}",
        ]
        lines += [f"  {x:>{width}}  {y}" for x, y in rows]
        return lines


def _tightest_lines(param: ParamInfo, found: Tightest, bound: str | None) -> list[str]:
    name = param.name
    if found.status == "none":
        return [
            f"no value of {name} in [{format_number(param.lo)}, {format_number(param.hi)}] "
            f"satisfies every trace: even {name} = {format_number(found.violating)} "  # type: ignore[arg-type]
            f"violates {found.violated_by}"
        ]
    value = format_number(found.value)  # type: ignore[arg-type]
    if found.status == "all":
        return [
            f"every value of {name} in [{format_number(param.lo)}, {format_number(param.hi)}] "
            f"satisfies every trace; the tightest is the range end {name} = {value}",
            f"  {bound}",
        ]
    lines = [
        f"tightest {name} = {value}",
        f"  {bound}",
        f"  every trace satisfies {name} = {value}; {name} = "
        f"{format_number(found.violating)} violates {found.violated_by}",  # type: ignore[arg-type]
    ]
    if param.gap_satisfies:
        lines.append(
            f"  (windows change only at sample-time differences: every {name} strictly "
            f"between {format_number(found.violating)} and {value} selects the same samples "  # type: ignore[arg-type]
            f"as {name} = {value}, up to the 1e-9 tolerance, and satisfies too)"
        )
    return lines


# --------------------------------------------------------------------------- verdicts


class _Verdicts:
    """``values -> does every trace satisfy the spec with them bound``, memoised and counted."""

    def __init__(self, spec: Spec, traces: Sequence[tuple[str, Trace]]) -> None:
        self.spec = spec
        self.traces = traces
        self.order = list(range(len(traces)))  # the last violating trace is tried first
        self.memo: dict[tuple[tuple[str, float], ...], str | None] = {}

    @property
    def evaluations(self) -> int:
        return len(self.memo)

    def violator(self, values: Mapping[str, float]) -> str | None:
        """The first trace that ``values`` violates (None: every trace satisfies)."""
        key = tuple(sorted(values.items()))
        if key in self.memo:
            return self.memo[key]
        bound = self.spec.bind(values)
        culprit = None
        for position, index in enumerate(self.order):
            label, trace = self.traces[index]
            verdicts = np.atleast_1d(bound.satisfied(trace))
            if not verdicts.all():
                culprit = label
                if trace.is_batched:
                    culprit += f" (batch row {int(np.argmin(verdicts))})"
                self.order.insert(0, self.order.pop(position))
                break
        self.memo[key] = culprit
        return culprit

    def holds(self, values: Mapping[str, float]) -> bool:
        return self.violator(values) is None


# --------------------------------------------------------------------------- searches

_SIGN = 0x8000_0000_0000_0000


def _ordered(value: float) -> int:
    """The float's rank among the floats: monotone, adjacent floats differ by 1 (0 = +-0)."""
    bits: int = struct.unpack("<Q", struct.pack("<d", value))[0]
    return -(bits ^ _SIGN) if bits & _SIGN else bits


def _from_ordered(rank: int) -> float:
    """The float of rank ``rank`` (the inverse of :func:`_ordered`; rank 0 is +0.0)."""
    bits = (-rank) | _SIGN if rank < 0 else rank
    (value,) = struct.unpack("<d", struct.pack("<Q", bits))
    return float(value)


def _bisect_floats(
    holds: Callable[[float], bool], good: float, bad: float, tolerance: float | None
) -> tuple[float, float]:
    """Shrink ``[bad, good]`` (either order) to adjacent floats, or to ``tolerance``.

    Invariant: ``holds(good)`` and not ``holds(bad)``. Bisects the ranks of the floats, so
    it ends in at most 64 steps even across zero and many binades.
    """
    while True:
        if tolerance is not None and abs(good - bad) <= tolerance:
            return good, bad
        g, b = _ordered(good), _ordered(bad)
        if abs(g - b) <= 1:
            return good, bad
        mid = _from_ordered((g + b) // 2)
        if holds(mid):
            good = mid
        else:
            bad = mid


def _tightest(
    verdicts: _Verdicts,
    param: ParamInfo,
    fixed: Mapping[str, float],
    *,
    candidates: NDArray[np.float64] | None,
    tolerance: float | None,
    loose: float | None = None,
) -> Tightest:
    """Mine one parameter with the others at ``fixed``.

    ``loose``, when given, is a value known to satisfy every trace (the previous point of
    a Pareto front): the search is bracketed by it instead of the loose end.
    """

    def violator(value: float) -> str | None:
        return verdicts.violator({**fixed, param.name: value})

    def holds(value: float) -> bool:
        return violator(value) is None

    tight = param.tight_end
    if loose is None:
        loose = param.loose_end
        culprit = violator(loose)
        if culprit is not None:
            return Tightest("none", None, loose, culprit)
    if holds(tight):
        return Tightest("all", tight)
    if candidates is not None:
        ordered = candidates if param.polarity > 0 else candidates[::-1]  # tight -> loose
        bad = 0
        good = int(np.flatnonzero(ordered == loose)[0])
        while good - bad > 1:
            mid = (good + bad) // 2
            if holds(float(ordered[mid])):
                good = mid
            else:
                bad = mid
        value, tighter = float(ordered[good]), float(ordered[bad])
    else:
        value, tighter = _bisect_floats(holds, loose, tight, tolerance)
    return Tightest("found", value, tighter, violator(tighter))


def time_candidates(
    traces: Iterable[Trace], lo: float, hi: float, *, limit: int | None = None
) -> NDArray[np.float64] | None:
    """The sample-time differences ``t_j - t_i`` (``j >= i``) in ``[lo, hi]``, with the ends.

    These are the values at which a window bound can change which samples a window selects
    (docs/semantics.md). Each difference is rounded to 10 decimals (``0.30000000000000004``
    -> ``0.3``; far inside the 1e-9 window tolerance). A uniformly sampled trace (every
    time within 1e-10 of ``t_0 + k * dt``) contributes ``round(k * dt)``, O(n); any other
    trace every lag's differences up to ``hi``.

    Returns:
        The sorted distinct values, ``lo`` and ``hi`` included; None when there would be more
        than ``limit`` (default :data:`MAX_CANDIDATES`).
    """
    limit = MAX_CANDIDATES if limit is None else limit
    found: list[NDArray[np.float64]] = [np.array([lo, hi], dtype=np.float64)]
    total = 2
    slack = 2 * _WINDOW_TOLERANCE
    for trace in traces:
        t = np.asarray(trace.times, dtype=np.float64)
        n = t.size
        if n == 0:
            continue
        dt = (t[-1] - t[0]) / (n - 1) if n > 1 else 0.0
        if n > 1 and dt > 4 * _WINDOW_TOLERANCE:
            uniform = np.max(np.abs(t - (t[0] + np.arange(n) * dt))) <= 1e-10
        else:
            uniform = False
        if uniform:
            first = max(0, math.floor((lo - slack) / dt))
            last = min(n - 1, math.ceil((hi + slack) / dt))
            parts = [np.arange(first, last + 1) * dt] if first <= last else []
        else:
            parts = [np.zeros(1)]
            for lag in range(1, n):
                d = t[lag:] - t[:-lag]
                if d.min() > hi + slack:
                    break  # differences grow with the lag
                d = d[(d >= lo - slack) & (d <= hi + slack)]
                if d.size:
                    parts.append(np.unique(np.round(d, _DECIMALS)))
                    total += parts[-1].size
                    if total > limit:
                        return None
            total -= sum(part.size for part in parts)  # counted again below
        for part in parts:
            rounded = np.round(part, _DECIMALS)
            found.append(rounded[(rounded >= lo) & (rounded <= hi)])
            total += found[-1].size
        if total > limit:
            return None
    values = np.unique(np.concatenate(found))
    return values if values.size <= limit else None


# --------------------------------------------------------------------------- mining


def _labelled(traces: Trace | Iterable[Trace]) -> list[tuple[str, Trace]]:
    """The traces with a name each: the file, else ``trace i``."""
    items = [traces] if isinstance(traces, Trace) else list(traces)
    if not items:
        raise ConfigError("mining needs at least one trace")
    labelled = []
    for index, trace in enumerate(items):
        if not isinstance(trace, Trace):
            raise TypeError(f"expected a mtlfalsify.Trace, got {type(trace).__name__}")
        labelled.append((trace.path or f"trace {index}", trace))
    return labelled


def mine(
    spec: Spec,
    traces: Trace | Iterable[Trace],
    *,
    fixed: Mapping[str, float] | None = None,
    tolerance: float | None = None,
    grid: int = 21,
) -> MiningResult:
    """Find the tightest parameter value(s) for which every trace satisfies ``spec``.

    With one free parameter ``p`` of polarity ``s`` (+1: robustness non-decreasing in
    ``p``), the result is ``min S`` (s = +1) or ``max S`` (s = -1) of
    ``S = {v in [lo, hi] : satisfied(phi[p := v], trace) for every trace}``, where
    ``satisfied`` is ``check``'s verdict at the first sample; exact over the floats or the
    sample-time differences (module docstring). With two, the Pareto front of tightest pairs
    over ``grid`` values of the first.

    Args:
        spec: A parametric spec.
        traces: One trace or several; a batched trace counts every row.
        fixed: Parameters held at a value, leaving one or two free.
        tolerance: Stop bisections once the bracket is this narrow (None: exact).
        grid: How many values of the first of two parameters to sample (>= 2).

    Returns:
        The :class:`MiningResult`.

    Raises:
        SpecError: The spec has no free parameter, or more than two.
        UnknownNameError: ``fixed`` names something that is not a parameter of the spec.
        ConfigError: A fixed value outside its range, no traces, a bad tolerance or grid.
        TraceError: A trace lacks a signal the spec reads, or arithmetic is not finite.
    """
    fixed = {name: float(value) for name, value in (fixed or {}).items()}
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise ConfigError(f"the tolerance must be a finite number >= 0, got {tolerance}")
    if grid < 2:
        raise ConfigError(f"the grid needs at least 2 values, got {grid}")
    declared = params_of(spec.formula)
    for name in fixed:
        if name not in declared:
            raise UnknownNameError("parameter", name, declared)
    held = spec.bind(fixed)  # range checks of the fixed values
    free = [name for name in declared if name not in fixed]
    _check_free(spec, free)
    labelled = _labelled(traces)
    corner = held.bind({name: declared[name].lo for name in free})
    for _, trace in labelled:
        corner.check_signals(trace)
    polarity = polarities(held.formula)
    in_bounds, in_thresholds = bound_positions(held.formula), threshold_params(held.formula)
    infos, candidates = [], {}
    for name in free:
        param = declared[name]
        positions = in_bounds.get(name, frozenset())
        kind = (
            "mixed" if positions and name in in_thresholds else "time" if positions else "threshold"
        )
        values = None
        if kind == "time" and positions in ({"lo"}, {"hi"}):
            values = time_candidates((t for _, t in labelled), param.lo, param.hi)
        candidates[name] = values
        method = "bisection" if values is None else "candidates"
        # a parameter that no longer moves robustness (0 * p) has either direction
        sign = polarity.get(name, 1)
        bound = next(iter(positions)) if values is not None else None
        infos.append(ParamInfo(name, param.lo, param.hi, sign, kind, method, bound))
    verdicts = _Verdicts(spec, labelled)
    tightest = front = sampled = None
    bound_text = None
    if len(infos) == 1:
        (info,) = infos
        tightest = _tightest(
            verdicts, info, fixed, candidates=candidates[info.name], tolerance=tolerance
        )
        if tightest.value is not None:
            bound_text = spec.bind({**fixed, info.name: tightest.value}).text
    else:
        sampled, front = _front(verdicts, infos, fixed, candidates, tolerance, grid)
    return MiningResult(
        spec=spec.name,
        path=spec.path,
        formula=spec.text,
        until=spec.until,
        params=tuple(infos),
        fixed=fixed,
        traces=tuple(label for label, _ in labelled),
        tightest=tightest,
        front=front,
        grid=sampled,
        bound=bound_text,
        evaluations=verdicts.evaluations,
        tolerance=tolerance,
    )


def _check_free(spec: Spec, free: list[str]) -> None:
    if not free and spec.params:
        raise SpecError(
            f"spec '{spec.name}' has every parameter fixed, so there is nothing to mine; "
            "leave one or two free",
            path=spec.path,
        )
    if not free:
        raise SpecError(
            f"spec '{spec.name}' has no parameter, so there is nothing to mine; declare one "
            "with 'param NAME in [lo, hi]' and use it in a threshold or a time bound",
            path=spec.path,
        )
    if len(free) > 2:
        raise SpecError(
            f"spec '{spec.name}' has {len(free)} free parameters ({', '.join(free)}); mining "
            "finds one parameter or the Pareto front of two: fix the others with "
            "--param NAME=VALUE (fixed=... in Python)",
            path=spec.path,
        )


def _grid_values(
    param: ParamInfo, candidates: NDArray[np.float64] | None, start: float, stop: float, size: int
) -> list[float]:
    """At most ``size`` values of ``param`` from ``start`` (tight) to ``stop`` (loose), ends kept.

    Evenly spaced for a bisected parameter; the sample-time differences in between, evenly
    thinned, for a candidate one.
    """
    low, high = min(start, stop), max(start, stop)
    if candidates is None:
        values = np.unique(np.linspace(low, high, size))
    else:
        values = candidates[(candidates >= low) & (candidates <= high)]
        if values.size > size:
            picks = np.linspace(0, values.size - 1, size).round().astype(int)
            values = values[np.unique(picks)]
    ordered = [float(v) for v in values]
    return ordered if param.polarity > 0 else ordered[::-1]


def _front(
    verdicts: _Verdicts,
    infos: list[ParamInfo],
    fixed: Mapping[str, float],
    candidates: Mapping[str, NDArray[np.float64] | None],
    tolerance: float | None,
    grid: int,
) -> tuple[tuple[tuple[float, float | None], ...], tuple[tuple[float, float], ...]]:
    """Sample the first parameter, mine the second at each value; keep the Pareto points.

    The first parameter ``a`` is sampled between the two ends of the front, both mined
    exactly: ``a_0``, its tightest value with the second parameter ``b`` at its loose end
    (no tighter ``a`` has any ``b``), and ``a_1``, its tightest value with ``b`` at its
    tight end (from there on the tightest ``b`` is the tight end).
    """
    first, second = infos

    def tightest_first(b: float) -> Tightest:
        return _tightest(
            verdicts,
            first,
            {**fixed, second.name: b},
            candidates=candidates[first.name],
            tolerance=tolerance,
        )

    start = tightest_first(second.loose_end)
    if start.value is None:
        return ((first.loose_end, None),), ()
    stop = tightest_first(second.tight_end)
    end = first.loose_end if stop.value is None else stop.value
    sampled: list[tuple[float, float | None]] = []
    front: list[tuple[float, float]] = []
    loose: float | None = None
    for a in _grid_values(first, candidates[first.name], start.value, end, grid):
        found = _tightest(
            verdicts,
            second,
            {**fixed, first.name: a},
            candidates=candidates[second.name],
            tolerance=tolerance,
            loose=loose,
        )
        sampled.append((a, found.value))
        if found.value is None:
            continue
        loose = found.value  # stays satisfying as the first parameter loosens
        if not front or found.value != front[-1][1]:
            front.append((a, found.value))
    return tuple(sampled), tuple(front)


# --------------------------------------------------------------------------- plot


def plot_front(result: MiningResult) -> Figure:
    """Draw the Pareto front of a two-parameter :class:`MiningResult`.

    The sampled tightest pairs are joined as a staircase (the conservative boundary: at a
    value of the first parameter between two samples, the second sample's tighter
    neighbour's value is known to satisfy), the Pareto points are marked, and the side of
    the staircase where every trace is satisfied is shaded.

    Raises:
        MissingDependencyError: matplotlib is not installed (extra ``plot``).
        ConfigError: The result is not of two parameters.
    """
    if result.front is None or result.grid is None:
        raise ConfigError("only the Pareto front of two parameters can be plotted")
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingDependencyError("matplotlib", "plot") from None
    first, second = result.params
    figure = Figure(figsize=(6.0, 4.5), layout="constrained")
    axes = figure.add_subplot()
    points = [(a, b) for a, b in result.grid if b is not None]
    if points:
        xs, ys = zip(*points, strict=True)
        # from tight to loose in the first parameter; each b holds up to the next sample
        step: Literal["post", "pre"] = "post" if first.polarity > 0 else "pre"
        order = np.argsort(xs)
        x, y = np.asarray(xs)[order], np.asarray(ys)[order]
        axes.step(x, y, where=step, color="C0", label="tightest pairs (sampled)")
        axes.fill_between(
            x,
            y,
            second.loose_end,
            step=step,
            alpha=0.2,
            color="C2",
            label="every trace satisfied",
        )
    if result.front:
        fx, fy = zip(*result.front, strict=True)
        axes.plot(fx, fy, "o", color="C3", label="Pareto front")
    sampled = [a for a, _ in result.grid]
    low, high = min(sampled), max(sampled)
    pad = 0.1 * (high - low) if high > low else 0.05 * (first.hi - first.lo)
    # the front spans the sampled values of the first parameter, not necessarily its range
    axes.set_xlim(max(first.lo, low - pad), min(first.hi, high + pad))
    axes.set_ylim(min(second.lo, second.hi), max(second.lo, second.hi))
    axes.set_xlabel(f"{first.name} ({first.direction} is tightest)")
    axes.set_ylabel(f"{second.name} ({second.direction} is tightest)")
    axes.set_title(f"{result.spec}: {result.formula}", fontsize="small")
    axes.legend(loc="best", fontsize="small")
    return figure


def save_front(result: MiningResult, path: str | Path, *, force: bool = False) -> Path:
    """Draw :func:`plot_front` and write it with :func:`mtlfalsify.plot.save_figure`."""
    from mtlfalsify.plot import save_figure

    return save_figure(plot_front(result), path, force=force)
