"""Search spaces: the unit box [0, 1]^d <-> initial states and parameterised input signals.

A falsifier searches the unit box; :class:`SearchSpace` decodes a batch of unit-box points into
``x0`` (name -> ``(B,)``) and input signals (name -> ``(B, T)``) for
:meth:`~mtlfalsify.falsify.system.System.simulate`, and encodes control points back
(:meth:`SearchSpace.to_unit`). The point layout is: the initial states in the order given, then
for each input its ``k`` control values, then (piecewise-constant inputs with a minimum dwell
only) its ``k - 1`` switch-time coordinates.

Minimum dwell (ARCH-COMP instance 2). A piecewise-constant input with ``k`` segments over
``[0, H]`` and minimum dwell ``d`` (``k d <= H``) has segment durations
``D_j = d + L w_j`` with slack ``L = H - k d`` and weights ``w`` on the probability simplex.
The ``k - 1`` switch coordinates ``u_1..u_{k-1}`` map to ``w`` by stick breaking with the
inverse CDF of Beta(1, k - j):

    b_j = 1 - (1 - u_j)^(1 / (k - j)),   w_j = b_j (1 - w_1 - ... - w_{j-1}),   w_k = rest.

The map is a bijection from the open box to the open simplex, so every switch sequence with all
segments at least ``d`` long is reachable, none other is, and a uniform point of the box gives a
*uniform* point of the set of valid switch sequences (the spacings of uniform order statistics).

>>> space = SearchSpace(initial={"x": (0.0, 2.0)},
...                     inputs={"u": InputSignal((0.0, 1.0), control_points=2,
...                                              interpolation="constant")},
...                     horizon=2.0, dt=1.0)
>>> x0, inputs = space.decode(np.array([[0.5, 0.25, 1.0]]))
>>> float(x0["x"][0]), inputs["u"].tolist()
(1.0, [[0.25, 1.0, 1.0]])
"""

from __future__ import annotations

import numbers
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from mtlfalsify.errors import ConfigError

FloatArray = NDArray[np.float64]
Interpolation = Literal["constant", "linear", "pchip"]
INTERPOLATIONS = ("constant", "linear", "pchip")
#: The most samples a space's signals may have (``horizon / dt + 1``): 10^7 floats are 80 MB a
#: signal for each candidate; more is a typo'd dt, not a falsification problem.
MAX_SAMPLES = 10_000_000
#: The most unit-box coordinates (initial states plus control values and switch times).
MAX_DIM = 100_000


@dataclass(frozen=True)
class InputSignal:
    """A bounded input signal parameterised by ``control_points`` values.

    Args:
        bounds: ``(lo, hi)`` with ``lo <= hi``; every sample of the signal lies in it.
        control_points: Number ``k >= 1`` of control values. ``constant``: ``k`` segments;
            ``linear``/``pchip``: ``k`` knots at ``linspace(0, horizon, k)`` (``k >= 2``).
        interpolation: ``"constant"`` (piecewise constant, left-closed segments), ``"linear"``
            or ``"pchip"`` (monotone cubic: never overshoots the knot values, so it stays
            within the bounds).
        min_dwell: For ``constant`` only: the switch times become search parameters and every
            segment lasts at least ``min_dwell`` (module docstring); None gives ``k`` equal
            segments.
    """

    bounds: tuple[float, float]
    control_points: int
    interpolation: Interpolation = "pchip"
    min_dwell: float | None = None

    @property
    def n_params(self) -> int:
        """Unit-box coordinates this input takes: ``k`` values (+ ``k - 1`` switch times)."""
        k = self.control_points
        return k + (k - 1 if self.min_dwell is not None else 0)


def _number(what: str, value: object) -> float:
    """``value`` as a float: an int or float (numpy's too), never a bool or a string."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ConfigError(f"{what} is too large for a float") from None


def _mapping(what: str, value: object) -> Mapping[Any, Any]:
    """``value`` as a mapping (None: empty)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{what} must be a mapping, got {type(value).__name__}")
    return value


def _pair(what: str, value: object) -> tuple[float, float]:
    """``[lo, hi]`` of numbers."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Collection):
        raise ConfigError(f"{what} must be a pair [lo, hi], got {value!r}")
    if len(value) != 2:
        raise ConfigError(f"{what} must be a pair [lo, hi], got {len(value)} values")
    lo, hi = value
    return _number(what, lo), _number(what, hi)


def _input_from_dict(what: str, data: object) -> InputSignal:
    """One input signal of :meth:`SearchSpace.from_dict`."""
    if not isinstance(data, Mapping) or "bounds" not in data:
        raise ConfigError(f"{what}: needs bounds: [lo, hi] (and may have control_points)")
    extra = sorted(map(str, set(data) - {"bounds", "control_points", "interpolation", "min_dwell"}))
    if extra:
        raise ConfigError(
            f"{what}: unknown keys {extra} (known: bounds, control_points, interpolation, "
            "min_dwell)"
        )
    k = data.get("control_points", 2)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise ConfigError(f"{what}.control_points must be an integer, got {k!r}")
    if k > MAX_DIM:
        raise ConfigError(f"{what}.control_points is {k:,}; at most {MAX_DIM:,}")
    interpolation = data.get("interpolation", "pchip")
    if not isinstance(interpolation, str):
        raise ConfigError(f"{what}.interpolation must be one of {', '.join(INTERPOLATIONS)}")
    dwell = data.get("min_dwell")
    return InputSignal(
        _pair(f"{what}.bounds", data["bounds"]),
        int(k),
        interpolation,  # type: ignore[arg-type]
        None if dwell is None else _number(f"{what}.min_dwell", dwell),
    )


def _check_bounds(what: str, bounds: object) -> tuple[float, float]:
    try:
        # bounds not iterable, or not of two numbers: TypeError or ValueError, caught below
        lo, hi = (float(b) for b in cast("Iterable[Any]", bounds))
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: bounds must be a pair (lo, hi), got {bounds!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
        raise ConfigError(f"{what}: bounds must be finite with lo <= hi, got ({lo}, {hi})")
    return lo, hi


class SearchSpace:
    """The falsification search space: an initial-state box and bounded input signals.

    Args:
        initial: Name -> ``(lo, hi)`` for each initial state.
        inputs: Name -> :class:`InputSignal`.
        horizon: The end time ``H > 0``; signals are sampled on ``[0, H]``.
        times: Explicit sample times (strictly increasing, from 0 to ``horizon``), or
        dt: a sampling step, giving ``0, dt, 2 dt, ..., H`` (``H`` must be a multiple of dt).

    Raises:
        ConfigError: On bad bounds, counts, interpolation names, dwell, or sampling times.
    """

    def __init__(
        self,
        initial: Mapping[str, tuple[float, float]] | None = None,
        inputs: Mapping[str, InputSignal] | None = None,
        *,
        horizon: float,
        times: ArrayLike | None = None,
        dt: float | None = None,
    ) -> None:
        self.horizon = _number("horizon", horizon)
        if not np.isfinite(self.horizon) or self.horizon <= 0:
            raise ConfigError(f"horizon must be positive and finite, got {horizon!r}")
        self.initial = {
            name: _check_bounds(f"initial '{name}'", b) for name, b in (initial or {}).items()
        }
        self.inputs = {name: self._check_input(name, sig) for name, sig in (inputs or {}).items()}
        both = sorted(set(self.initial) & set(self.inputs))
        if both:
            raise ConfigError(f"names used both as initial state and input: {both}")
        self.times = self._make_times(times, dt)
        self.dim = len(self.initial) + sum(s.n_params for s in self.inputs.values())
        if self.dim == 0:
            raise ConfigError("the search space is empty: give initial states or inputs")
        if self.dim > MAX_DIM:
            raise ConfigError(
                f"the search space has {self.dim:,} coordinates; at most {MAX_DIM:,} "
                "(mtlfalsify.falsify.space.MAX_DIM)"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "space") -> SearchSpace:
        """A search space from plain data, as a YAML or JSON config writes it.

        ``{"initial": {name: [lo, hi]}, "inputs": {name: {"bounds": [lo, hi],
        "control_points": k, "interpolation": "pchip", "min_dwell": d}}, "horizon": H,
        "dt": dt}``; ``initial`` and ``inputs`` are optional (one of them must give a
        coordinate), and so are an input's ``control_points`` (2), ``interpolation``
        (``pchip``) and ``min_dwell`` (None).

        >>> space = SearchSpace.from_dict({"initial": {"theta0": [-0.1, 0.1]}, "horizon": 5,
        ...     "dt": 0.05, "inputs": {"gust": {"bounds": [-3, 3], "control_points": 6}}})
        >>> space.dim, space.times.size
        (7, 101)

        Args:
            data: The mapping.
            where: Its name in messages (``falsification.space``, ``space[1]``).

        Raises:
            ConfigError: Naming ``where`` and the key, on unknown or missing keys and on
                values of the wrong type or out of range.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
        unknown = sorted(map(str, set(data) - {"initial", "inputs", "horizon", "dt"}))
        if unknown or not {"horizon", "dt"} <= set(data):
            raise ConfigError(
                f"{where}: needs horizon and dt, may have initial and inputs; got "
                f"{sorted(map(str, data))}"
            )
        initial = _mapping(f"{where}.initial", data.get("initial"))
        inputs = {
            str(name): _input_from_dict(f"{where}.inputs.{name}", signal)
            for name, signal in _mapping(f"{where}.inputs", data.get("inputs")).items()
        }
        try:
            return cls(
                initial={str(k): _pair(f"{where}.initial.{k}", v) for k, v in initial.items()},
                inputs=inputs,
                horizon=_number(f"{where}.horizon", data["horizon"]),
                dt=_number(f"{where}.dt", data["dt"]),
            )
        except ConfigError as exc:
            message = str(exc)
            located = message if message.startswith(where) else f"{where}: {message}"
            raise ConfigError(located) from None

    def _check_input(self, name: str, sig: InputSignal) -> InputSignal:
        if not isinstance(sig, InputSignal):
            raise ConfigError(f"input '{name}': expected an InputSignal, got {type(sig).__name__}")
        sig = replace(sig, bounds=_check_bounds(f"input '{name}'", sig.bounds))
        if sig.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"input '{name}': unknown interpolation '{sig.interpolation}' "
                f"(known: {', '.join(INTERPOLATIONS)})"
            )
        k = sig.control_points
        minimum = 1 if sig.interpolation == "constant" else 2
        if not isinstance(k, (int, np.integer)) or k < minimum:
            raise ConfigError(
                f"input '{name}': {sig.interpolation} interpolation needs an integer "
                f"control_points >= {minimum}, got {k!r}"
            )
        if sig.min_dwell is not None:
            if sig.interpolation != "constant":
                raise ConfigError(
                    f"input '{name}': min_dwell applies to constant interpolation only"
                )
            if not np.isfinite(sig.min_dwell) or sig.min_dwell < 0:
                raise ConfigError(f"input '{name}': min_dwell must be >= 0, got {sig.min_dwell!r}")
            if k * sig.min_dwell > self.horizon * (1 + 1e-12):
                raise ConfigError(
                    f"input '{name}': {k} segments of at least {sig.min_dwell} do not fit in "
                    f"the horizon {self.horizon}; use at most {int(self.horizon // sig.min_dwell)}"
                )
        return sig

    def _make_times(self, times: ArrayLike | None, dt: float | None) -> FloatArray:
        if (times is None) == (dt is None):
            raise ConfigError("give exactly one of times= or dt=")
        if dt is not None:
            if not np.isfinite(dt) or dt <= 0:
                raise ConfigError(f"dt must be positive, got {dt!r}")
            n = round(self.horizon / dt)
            if n + 1 > MAX_SAMPLES:
                raise ConfigError(
                    f"horizon {self.horizon} / dt {dt} gives {n + 1:,} samples; at most "
                    f"{MAX_SAMPLES:,} (mtlfalsify.falsify.space.MAX_SAMPLES)"
                )
            if n < 1 or abs(n * dt - self.horizon) > 1e-9 * max(1.0, self.horizon):
                raise ConfigError(f"horizon {self.horizon} is not a multiple of dt {dt}")
            t = np.linspace(0.0, self.horizon, n + 1)
        else:
            t = np.asarray(times, dtype=np.float64)
            if t.ndim != 1 or t.size < 2 or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
                raise ConfigError(
                    "times must be a finite, strictly increasing 1-D array of >= 2 samples"
                )
            if t[0] != 0.0 or abs(t[-1] - self.horizon) > 1e-9 * max(1.0, self.horizon):
                raise ConfigError(f"times must run from 0 to the horizon {self.horizon}")
        t.setflags(write=False)
        return t

    # ---------------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """A name per unit-box coordinate: ``x``, ``u[j]`` (values), ``u.switch[j]``."""
        names = list(self.initial)
        for name, sig in self.inputs.items():
            names += [f"{name}[{j}]" for j in range(sig.control_points)]
            if sig.min_dwell is not None:
                names += [f"{name}.switch[{j}]" for j in range(sig.control_points - 1)]
        return tuple(names)

    def _as_points(self, points: ArrayLike) -> FloatArray:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 1:
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != self.dim:
            raise ConfigError(f"points must have shape (B, {self.dim}), got {np.shape(points)}")
        if not np.isfinite(p).all() or p.min(initial=0.0) < 0 or p.max(initial=0.0) > 1:
            raise ConfigError("points must lie in the unit box [0, 1]^d")
        return p

    def decode_controls(
        self, points: ArrayLike
    ) -> tuple[dict[str, FloatArray], dict[str, tuple[FloatArray, FloatArray]]]:
        """Map unit-box points ``(B, d)`` to ``x0`` and control points.

        Values map affinely, ``lo + u (hi - lo)`` (clipped to ``[lo, hi]``, which only
        removes rounding). Control times are the knot times
        (``linear``/``pchip``: ``linspace(0, H, k)``) or segment start times (``constant``:
        equal segments, or the dwell-respecting stick-breaking map of the module docstring).

        Returns:
            ``(x0, controls)``: ``x0[name]`` has shape ``(B,)``; ``controls[name]`` is
            ``(times, values)``, each ``(B, k)``.
        """
        p = self._as_points(points)
        x0 = {}
        col = 0
        for name, (lo, hi) in self.initial.items():
            # the clip removes rounding only: lo + 1 * (hi - lo) can exceed hi by an ulp
            x0[name] = np.clip(lo + p[:, col] * (hi - lo), lo, hi)
            col += 1
        controls = {}
        for name, sig in self.inputs.items():
            k = sig.control_points
            lo, hi = sig.bounds
            values = np.clip(lo + p[:, col : col + k] * (hi - lo), lo, hi)
            col += k
            if sig.min_dwell is not None:
                starts = self._switch_times(p[:, col : col + k - 1], sig)
                col += k - 1
            else:
                grid = np.linspace(0.0, self.horizon, k + (sig.interpolation == "constant"))
                starts = np.broadcast_to(grid[:k], values.shape).copy()
            controls[name] = (starts, values)
        return x0, controls

    def _switch_times(self, u: FloatArray, sig: InputSignal) -> FloatArray:
        """Segment starts ``(B, k)`` from switch coordinates ``(B, k - 1)`` by stick breaking."""
        k = sig.control_points
        dwell = float(sig.min_dwell or 0.0)
        slack = max(self.horizon - k * dwell, 0.0)
        remaining = np.ones(u.shape[0])
        durations = np.empty((u.shape[0], k))
        for j in range(k - 1):
            share = remaining * (1.0 - (1.0 - u[:, j]) ** (1.0 / (k - 1 - j)))
            durations[:, j] = dwell + slack * share
            remaining = remaining - share
        durations[:, k - 1] = dwell + slack * remaining
        starts = np.zeros_like(durations)
        starts[:, 1:] = np.cumsum(durations[:, :-1], axis=1)
        return starts

    def signals(
        self, controls: Mapping[str, tuple[FloatArray, FloatArray]]
    ) -> dict[str, FloatArray]:
        """Sample each input's control points on :attr:`times`, giving ``(B, T)`` arrays.

        ``constant``: the value of the last segment whose start is ``<= t``; ``linear``:
        ``numpy.interp``-style interpolation between knots; ``pchip``: the monotone cubic of
        Fritsch and Carlson (scipy ``PchipInterpolator``), whose range is that of its knots.
        """
        out = {}
        t = self.times
        for name, sig in self.inputs.items():
            starts, values = controls[name]
            if sig.interpolation == "constant":
                seg = (t[None, None, :] >= starts[:, :, None]).sum(axis=1) - 1
                out[name] = np.take_along_axis(values, seg, axis=1)
            elif sig.interpolation == "linear":
                knots = starts[0]
                idx = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
                w = (t - knots[idx]) / (knots[idx + 1] - knots[idx])
                curve = values[:, idx] * (1 - w) + values[:, idx + 1] * w
            else:
                curve = PchipInterpolator(starts[0], values, axis=1)(t)
            if sig.interpolation != "constant":
                # clip only removes rounding: both interpolants stay within their knot values
                out[name] = np.clip(curve, *sig.bounds)
        return out

    def decode(self, points: ArrayLike) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
        """Map unit-box points ``(B, d)`` to ``(x0, inputs)`` for ``System.simulate``."""
        x0, controls = self.decode_controls(points)
        return x0, self.signals(controls)

    def to_unit(
        self,
        x0: Mapping[str, ArrayLike],
        controls: Mapping[str, tuple[ArrayLike, ArrayLike]],
    ) -> FloatArray:
        """Inverse of :meth:`decode_controls`: ``x0`` and ``(times, values)`` -> points ``(B, d)``.

        Degenerate bounds (``lo == hi``) encode as 0.5. Segment times of a dwell input invert
        the stick breaking: ``b_j = w_j / (1 - w_1 - ... - w_{j-1})``,
        ``u_j = 1 - (1 - b_j)^(k - j)``.

        Raises:
            ConfigError: If a value is out of bounds or a switch sequence violates the dwell.
        """
        blocks = []
        for name, (lo, hi) in self.initial.items():
            value = np.atleast_1d(np.asarray(x0[name], dtype=np.float64))
            blocks.append(self._unit_values(f"initial '{name}'", value, lo, hi)[:, None])
        for name, sig in self.inputs.items():
            starts, values = (
                np.atleast_2d(np.asarray(a, dtype=np.float64)) for a in controls[name]
            )
            blocks.append(self._unit_values(f"input '{name}'", values, *sig.bounds))
            if sig.min_dwell is not None:
                blocks.append(self._unit_switches(name, starts, sig))
        batch = max(b.shape[0] for b in blocks)
        return np.concatenate([np.broadcast_to(b, (batch, b.shape[1])) for b in blocks], axis=1)

    @staticmethod
    def _unit_values(what: str, values: FloatArray, lo: float, hi: float) -> FloatArray:
        tol = 1e-9 * max(1.0, abs(lo), abs(hi))
        if values.min() < lo - tol or values.max() > hi + tol:
            raise ConfigError(f"{what}: value outside its bounds ({lo}, {hi})")
        if hi == lo:
            return np.full(values.shape, 0.5)
        return np.clip((values - lo) / (hi - lo), 0.0, 1.0)

    def _unit_switches(self, name: str, starts: FloatArray, sig: InputSignal) -> FloatArray:
        k = sig.control_points
        dwell = float(sig.min_dwell or 0.0)
        slack = self.horizon - k * dwell
        ends = np.concatenate([starts[:, 1:], np.full((starts.shape[0], 1), self.horizon)], axis=1)
        durations = ends - starts
        tol = 1e-9 * max(1.0, self.horizon)
        if np.any(np.abs(starts[:, 0]) > tol) or np.any(durations < dwell - tol):
            raise ConfigError(f"input '{name}': segments must start at 0 and last >= {dwell}")
        if slack <= tol:
            return np.full((starts.shape[0], k - 1), 0.5)
        w = np.clip((durations - dwell) / slack, 0.0, 1.0)
        remaining = np.ones(starts.shape[0])
        u = np.empty((starts.shape[0], k - 1))
        for j in range(k - 1):
            b = np.divide(w[:, j], remaining, out=np.zeros_like(remaining), where=remaining > 0)
            u[:, j] = 1.0 - (1.0 - np.clip(b, 0.0, 1.0)) ** (k - 1 - j)
            remaining = np.maximum(remaining - w[:, j], 0.0)
        return u
