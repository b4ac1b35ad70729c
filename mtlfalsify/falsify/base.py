"""The falsifier ask/tell protocol and the result of a falsification run.

A falsifier minimises robustness over the unit box [0, 1]^d (the paper's eq. (7) after the
:class:`~mtlfalsify.falsify.space.SearchSpace` change of variables). It never sees the system:
``ask(n)`` proposes ``n`` points, the caller simulates and monitors them, ``tell(points, rho)``
reports their robustness. Constructors store parameters only (the scikit-learn rule);
:meth:`Falsifier.reset` builds the state, so one instance can run many times, and the same
seed gives the same sequence of proposals.

>>> import numpy as np
>>> from mtlfalsify.falsify.uniform import UniformRandom
>>> opt = UniformRandom(seed=1)
>>> opt.reset(dim=2)
>>> points = opt.ask(3)
>>> points.shape, bool(((0 <= points) & (points <= 1)).all())
((3, 2), True)
>>> opt.tell(points, np.array([1.0, -0.5, 2.0]))
"""

from __future__ import annotations

import inspect
import json
import math
import os
import secrets
import shutil
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import ConfigError, WriteError
from mtlfalsify.trace import Trace

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]
Seed = int | np.random.Generator | None
SCHEMA_VERSION = 1


class Falsifier(ABC):
    """Base class of the ask/tell falsifiers.

    Args:
        seed: An int (reproducible), a Generator (consumed; reproducible only if the caller
            re-seeds it), or None (fresh entropy).

    Subclasses implement :meth:`_start`, :meth:`ask` and :meth:`tell`, and set
    :attr:`batch_size`, the number of points they like to be asked for at once.
    """

    name: ClassVar[str]
    #: True for a falsifier that differentiates through the system's ``simulate_torch``
    #: (:class:`~mtlfalsify.falsify.gradient.DifferentiableSystem`): the CLI then loads a
    #: built-in system's differentiable variant (:data:`mtlfalsify.systems.DIFFERENTIABLE_SYSTEMS`).
    needs_gradients: ClassVar[bool] = False
    #: Whether :func:`~mtlfalsify.falsify.falsify` starts with the corner phase
    #: (:mod:`~mtlfalsify.falsify.corners`) when its ``corners`` is None; ``corners=n`` asks
    #: for one whatever this says.
    corners_by_default: ClassVar[bool] = True
    #: True for a falsifier that ranks points of equal robustness by their atoms' truth
    #: changes (:meth:`mtlfalsify.spec.Spec.atom_switches`): :func:`~mtlfalsify.falsify.falsify`
    #: then computes them, for a spec that has ``atom_switches``, and calls
    #: :meth:`tell_with_switches` instead of :meth:`tell`.
    uses_atom_switches: bool = False

    def __init__(self, *, seed: Seed = 0) -> None:
        self.seed = seed

    def reset(self, dim: int, seed: Seed = None) -> None:
        """Start a fresh search over [0, 1]^dim (``seed`` overrides the constructor's)."""
        if not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ConfigError(f"the search space needs dimension >= 1, got {dim!r}")
        self.dim = int(dim)
        self.rng = np.random.default_rng(self.seed if seed is None else seed)
        self._start()

    @property
    @abstractmethod
    def batch_size(self) -> int:
        """How many points one round proposes."""

    @abstractmethod
    def _start(self) -> None:
        """Initialise the search state after :meth:`reset` set ``dim`` and ``rng``."""

    @abstractmethod
    def ask(self, n: int) -> FloatArray:
        """Propose ``n`` points of the unit box, shape ``(n, dim)``."""

    @abstractmethod
    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Report the robustness ``(n,)`` of the ``points`` last returned by :meth:`ask`."""

    def tell_with_switches(
        self, points: FloatArray, robustness: FloatArray, switches: FloatArray
    ) -> None:
        """:meth:`tell`, with each point's atom truth changes ``(n,)`` (ignored here)."""
        self.tell(points, robustness)

    def get_params(self) -> dict[str, Any]:
        """The constructor's keyword parameters and their values, seed excluded."""
        names = inspect.signature(type(self).__init__).parameters
        return {name: getattr(self, name) for name in names if name not in {"self", "seed"}}


#: The most points a falsifier may ask for in one round (samples, a population, workers):
#: a round's traces are simulated at once, so more is memory, not search.
MAX_POINTS_PER_ROUND = 100_000


def check_count(owner: str, name: str, value: object, low: int, high: int) -> int:
    """``value`` as an option count in ``[low, high]``: an int (numpy's too), never a bool.

    Raises:
        ConfigError: ``owner: name must be an integer in [low, high], got value``.
    """
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or not (low <= value <= high)
    ):
        raise ConfigError(
            f"{owner}: {name} must be an integer in [{low:,}, {high:,}], got {value!r}"
        )
    return int(value)


def check_told(
    points: FloatArray, robustness: FloatArray, dim: int
) -> tuple[FloatArray, FloatArray]:
    """Validate a ``tell``: ``(n, dim)`` points and ``(n,)`` non-NaN robustness."""
    p = np.asarray(points, dtype=np.float64)
    rho = np.asarray(robustness, dtype=np.float64).reshape(-1)
    if p.ndim != 2 or p.shape[1] != dim or p.shape[0] != rho.size:
        raise ConfigError(
            f"tell() needs points (n, {dim}) and robustness (n,); got {p.shape}, {rho.shape}"
        )
    if np.isnan(rho).any():
        raise ConfigError("tell() got a NaN robustness")
    return p, rho


def check_switches(switches: FloatArray, n: int) -> FloatArray:
    """Validate :meth:`Falsifier.tell_with_switches`' counts: ``(n,)`` finite floats.

    Raises:
        ConfigError: Not one finite count per point.
    """
    counts = np.asarray(switches, dtype=np.float64).reshape(-1)
    if counts.shape != (n,) or not np.isfinite(counts).all():
        raise ConfigError(f"tell() needs one switch count per point ({n}), got {counts.shape}")
    return counts


@dataclass(frozen=True)
class RoundRecord:
    """One ask/simulate/tell round: totals so far and the round's own minimum."""

    round: int
    simulations: int
    round_min: float
    best_robustness: float
    elapsed: float


@dataclass(frozen=True)
class FalsificationResult:
    """What a falsification run found (see :func:`mtlfalsify.falsify`).

    ``falsified`` is ``robustness < 0`` (never set for robustness >= 0). ``simulations`` counts
    every simulated candidate; ``simulations_to_falsification`` is the 1-based position of the
    first falsifying candidate in proposal order (what a one-at-a-time run of the same
    falsifier would have used), None when not falsified. ``corners`` is the length of the
    corner phase (:mod:`mtlfalsify.falsify.corners`), the first round's proposals.
    ``simulation_time`` is spent in ``System.simulate``, ``robustness_time`` in the monitor,
    ``falsifier_time`` in everything else (proposals, decoding, bookkeeping).
    """

    falsified: bool
    robustness: float
    point: FloatArray
    x0: dict[str, float]
    controls: dict[str, dict[str, list[float]]]
    trace: Trace
    simulations: int
    simulations_to_falsification: int | None
    history: tuple[RoundRecord, ...]
    wall_time: float
    simulation_time: float
    robustness_time: float
    falsifier_time: float
    method: str
    options: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    spec_name: str = ""
    spec_text: str = ""
    input_names: tuple[str, ...] = ()
    corners: int = 0

    @property
    def inputs(self) -> dict[str, FloatArray]:
        """The best input signals, name -> ``(T,)`` sampled at ``trace.times``."""
        return {name: self.trace[name] for name in self.input_names if name in self.trace.names}

    def plot(self, runs: Sequence[FalsificationResult] | None = None, **kwargs: Any) -> Figure:
        """The counterexample's inputs and outputs with the spec's thresholds, and convergence.

        See :func:`mtlfalsify.falsify.figures.plot_result` (``runs``: results whose
        robustness-vs-simulations curves to draw, default this one); save the figure with
        :func:`mtlfalsify.plot.save_figure`. Needs the ``plot`` extra (matplotlib).
        """
        from mtlfalsify.falsify.figures import plot_result

        return plot_result(self, runs, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (infinities as the strings ``"inf"``/``"-inf"``), no trace."""
        return {
            "schema_version": SCHEMA_VERSION,
            "falsified": self.falsified,
            "robustness": _encode_float(self.robustness),
            "point": self.point.tolist(),
            "x0": self.x0,
            "controls": self.controls,
            "input_names": list(self.input_names),
            "simulations": self.simulations,
            "simulations_to_falsification": self.simulations_to_falsification,
            "corners": self.corners,
            "wall_time": self.wall_time,
            "simulation_time": self.simulation_time,
            "robustness_time": self.robustness_time,
            "falsifier_time": self.falsifier_time,
            "method": self.method,
            "options": self.options,
            "seed": self.seed,
            "spec_name": self.spec_name,
            "spec_text": self.spec_text,
            "history": [
                {
                    **vars(r),
                    "round_min": _encode_float(r.round_min),
                    "best_robustness": _encode_float(r.best_robustness),
                }
                for r in self.history
            ],
        }

    def save(self, folder: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``result.json``, the best trace ``trace.csv`` and ``spec.mtl`` into ``folder``.

        ``mtlfalsify check folder/trace.csv folder/spec.mtl`` re-checks the counterexample.
        Every file is first written (through :mod:`mtlfalsify.atomic`) into a staging folder
        beside ``folder``; a new ``folder`` is then that staging folder renamed, an existing one
        (``force``) gets the three files moved in, its other files left alone. A full disk or a
        read-only folder therefore leaves no half-written result behind. Files and folder get
        the umask's permissions.

        Raises:
            ConfigError: ``folder`` exists and ``force`` is false.
            WriteError: A file or folder cannot be written, with its path and the reason.
        """
        target = Path(folder)
        if target.exists() and not force:
            raise ConfigError(
                f"{target}: output folder exists; refusing to overwrite it without force=True "
                "(--force on the command line)"
            )
        # repr() keeps a plugin option that JSON cannot hold readable instead of failing
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False, default=repr)
        staging = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            staging.mkdir()  # mkdir, not mkdtemp: the umask's permissions, not 0700
        except OSError as exc:
            raise WriteError(
                f"cannot write here: {exc.strerror or exc}", path=str(target)
            ) from None
        try:
            self._write_files(staging, text, target)
            try:
                if not target.exists():
                    os.rename(staging, target)  # the whole result appears at once
                else:
                    for path in staging.iterdir():
                        os.replace(path, target / path.name)
            except OSError as exc:
                raise WriteError(f"cannot write: {exc.strerror or exc}", path=str(target)) from None
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return target

    def _write_files(self, staging: Path, text: str, target: Path) -> None:
        """Write the result's files into ``staging``; errors name the file under ``target``."""
        from mtlfalsify.atomic import atomic_write_text
        from mtlfalsify.csv_io import write_trace

        try:
            atomic_write_text(staging / "result.json", text + "\n")
            if self.spec_text:
                spec_line = f"spec {self.spec_name or 'falsified'} = {self.spec_text}\n"
                atomic_write_text(staging / "spec.mtl", spec_line)
            write_trace(self.trace, staging / "trace.csv")
        except WriteError as error:
            name = Path(error.path).name
            raise WriteError(error.message, path=str(target / name)) from None

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> FalsificationResult:
        """Read a result written by :meth:`save`."""
        from mtlfalsify.csv_io import read_trace

        target = Path(folder)
        try:
            data = json.loads((target / "result.json").read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{target}: cannot read result.json: {exc}") from None
        if data.get("schema_version") != SCHEMA_VERSION:
            raise ConfigError(f"{target}: unsupported result schema {data.get('schema_version')!r}")
        history = tuple(
            RoundRecord(
                **{
                    **r,
                    "round_min": _decode_float(r["round_min"]),
                    "best_robustness": _decode_float(r["best_robustness"]),
                }
            )
            for r in data["history"]
        )
        return cls(
            falsified=data["falsified"],
            robustness=_decode_float(data["robustness"]),
            point=np.asarray(data["point"], dtype=np.float64),
            x0=data["x0"],
            controls=data["controls"],
            trace=read_trace(target / "trace.csv"),
            simulations=data["simulations"],
            simulations_to_falsification=data["simulations_to_falsification"],
            history=history,
            wall_time=data["wall_time"],
            simulation_time=data["simulation_time"],
            robustness_time=data["robustness_time"],
            falsifier_time=data["falsifier_time"],
            method=data["method"],
            options=data["options"],
            seed=data["seed"],
            spec_name=data["spec_name"],
            spec_text=data["spec_text"],
            input_names=tuple(data["input_names"]),
            corners=data.get("corners", 0),  # results written before the corner phase: none
        )


def _encode_float(value: float) -> float | str:
    """JSON has no infinities: write them as strings (NaN never occurs here)."""
    return value if math.isfinite(value) else ("inf" if value > 0 else "-inf")


def _decode_float(value: float | str) -> float:
    return float(value)
