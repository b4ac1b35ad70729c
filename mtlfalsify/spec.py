"""The :class:`Spec` facade: a named, resolved formula that evaluates traces.

``parse``/``load``/``load_all`` turn ``.mtl`` text into :class:`Spec` objects; a Spec compiles
its monitor once, on first use, and answers the questions users ask of a trace:

* :meth:`Spec.robustness` -- rho(phi, 0), the robustness at the first sample (the paper's
  eq. (4)); a float, or shape ``(B,)`` for a batched trace;
* :meth:`Spec.satisfied` -- the Boolean verdict at the first sample (Boolean semantics, so
  ``x >= 0`` holds at ``x = 0`` although its robustness is 0);
* :meth:`Spec.first_violation_time` -- when a violated spec fails: for ``G[a,b] psi`` the
  first sample in the window where psi is false, else the first sample;
* the whole signals (:meth:`Spec.robustness_signal`, :meth:`Spec.satisfaction_signal`) and
  :meth:`Spec.explain` (the critical witness of a verdict);
* for a parametric spec (``param p in [lo, hi]``), :meth:`Spec.mine` -- the tightest value
  of ``p`` that every trace satisfies (docs/mining.md) -- and :meth:`Spec.bind`, which fixes
  parameters to numbers; a spec with an unbound parameter evaluates nothing.

>>> from mtlfalsify import Trace, parse
>>> spec = parse("G[0, 1] (x > 0)")
>>> trace = Trace([0.0, 0.5, 1.0, 1.5], {"x": [3.0, 2.0, 1.0, -1.0]})
>>> spec.robustness(trace), spec.satisfied(trace), spec.first_violation_time(trace)
(1.0, True, None)
>>> parse("G (x > 0)").first_violation_time(trace)
1.5
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.errors import (
    ConfigError,
    SpecError,
    SpecSemanticError,
    TraceError,
    UnknownNameError,
    did_you_mean,
)
from mtlfalsify.semantics._common import check_until_variant
from mtlfalsify.semantics.explain import Explanation, explain
from mtlfalsify.semantics.robustness import UNTIL_VARIANTS, Monitor, compile_formula
from mtlfalsify.semantics.violation import first_violation_time
from mtlfalsify.syntax.ast import Formula, Param, Span, signals_of
from mtlfalsify.syntax.module import ConstDecl, LetDecl, ParamDecl
from mtlfalsify.syntax.params import ParamError, bind, first_use, params_of
from mtlfalsify.syntax.parser import parse_module
from mtlfalsify.syntax.printer import DISPLAY_LIMIT, format_formula
from mtlfalsify.syntax.resolve import resolve_module
from mtlfalsify.trace import Trace

if TYPE_CHECKING:
    from mtlfalsify.mining import MiningResult
    from mtlfalsify.online import OnlineMonitor

__all__ = ["UNTIL_VARIANTS", "Spec", "load", "load_all", "parse", "read_spec_text"]


class Spec:
    """A named specification: a resolved formula plus where it came from.

    Args:
        name: The spec's name (``spec NAME = ...``, or the file stem for a bare formula).
        formula: The resolved formula (constants folded, ``let`` inlined).
        path: The ``.mtl`` file it was read from, or ``"<string>"``.
        until: The until/since variant, one of :data:`UNTIL_VARIANTS` (default: the paper's
            strict until).
        definitions: The ``let``, ``const`` and ``param`` names of its file; a signal missing
            from a trace that looks like a misspelt definition gets that suggestion.
        source: The text of its file, quoted by errors located in it (an unbound parameter).

    Raises:
        ConfigError: ``until`` is not a known variant.
    """

    __slots__ = (
        "_monitor",
        "_params",
        "definitions",
        "formula",
        "name",
        "path",
        "source",
        "until",
    )

    def __init__(
        self,
        name: str,
        formula: Formula,
        *,
        path: str = "<string>",
        until: str = "strict",
        definitions: frozenset[str] = frozenset(),
        source: str | None = None,
    ) -> None:
        self.until = check_until_variant(until)
        self.name = name
        self.formula = formula
        self.path = path
        self.definitions = definitions
        self.source = source
        self._monitor: Monitor | None = None
        self._params: dict[str, Param] | None = None

    def __repr__(self) -> str:
        return f"Spec(name={self.name!r}, formula={self.text!r}, until={self.until!r})"

    @property
    def signals(self) -> frozenset[str]:
        """The names of the trace signals the formula reads."""
        return signals_of(self.formula)

    @property
    def text(self) -> str:
        """The formula in canonical text (``let`` definitions inlined, constants folded).

        A text over ``DISPLAY_LIMIT`` (100,000) characters is cut there and ends in
        ``" ..."``: inlining can make a short file's formula astronomically long.
        """
        return format_formula(self.formula, max_length=DISPLAY_LIMIT)

    @property
    def params(self) -> dict[str, tuple[float, float]]:
        """The parameters the formula uses, ``{name: (lo, hi)}`` in declaration order."""
        return {name: (p.lo, p.hi) for name, p in self._declared().items()}

    def _declared(self) -> dict[str, Param]:
        """The formula's parameter nodes by name (computed once: the formula is immutable)."""
        if self._params is None:
            self._params = params_of(self.formula)
        return self._params

    @property
    def monitor(self) -> Monitor:
        """The compiled monitor, built on first use and reused by every later call.

        Raises:
            SpecSemanticError: The spec has a parameter without a value (see :meth:`bind`).
        """
        if self._monitor is None:
            self._require_values()
            self._monitor = compile_formula(self.formula, until=self.until)
        return self._monitor

    def bind(self, values: Mapping[str, float] | None = None, /, **more: float) -> Spec:
        """Return this spec with parameters fixed to numbers: ``phi[p := v]``.

        ``spec.bind(p=2.5)`` (or ``spec.bind({"p": 2.5})``) substitutes 2.5 for ``p``
        wherever it occurs, thresholds and time bounds alike, and refolds the constants; a
        spec with every parameter bound evaluates traces like any other.

        Raises:
            UnknownNameError: A name that is not a parameter of the spec.
            ConfigError: A value outside the parameter's declared range, or not finite.
        """
        values = {**(values or {}), **more}
        declared = self.params
        for name, value in values.items():
            if name not in declared:
                raise UnknownNameError("parameter", name, declared)
            lo, hi = declared[name]
            if not lo <= value <= hi:
                raise ConfigError(
                    f"parameter '{name}' = {value} is outside its range [{lo}, {hi}] "
                    f"(declared in {self.path})"
                )
        try:
            formula = bind(self.formula, {name: float(v) for name, v in values.items()})
        except ParamError as error:
            raise self._located(error.message, error.span, error.expected) from None
        return Spec(
            self.name,
            formula,
            path=self.path,
            until=self.until,
            definitions=self.definitions,
            source=self.source,
        )

    def mine(
        self,
        traces: Trace | Iterable[Trace],
        *,
        fixed: Mapping[str, float] | None = None,
        tolerance: float | None = None,
        grid: int = 21,
    ) -> MiningResult:
        """The tightest parameter value(s) for which every trace satisfies the spec.

        For one free parameter ``p`` with robustness non-decreasing in ``p`` (its polarity,
        from the formula's structure), the least ``p`` in ``[lo, hi]`` with
        ``satisfied(phi[p := v], trace)`` for every trace -- the verdict ``check``
        reports; the greatest when robustness is non-increasing. For two, the Pareto front
        of tightest pairs over a grid of the first. See :func:`mtlfalsify.mining.mine`.

        Args:
            traces: One trace or several (batched traces count each row).
            fixed: Parameters to hold at a value (as :meth:`bind`), leaving one or two free.
            tolerance: Stop a bisection when the bracket is this narrow (default: exact, to
                adjacent floats).
            grid: Values of the first parameter at which a Pareto front is computed.

        Raises:
            SpecError: The spec has no free parameter, or more than two.
            TraceError: A trace lacks a signal, or arithmetic is not finite on it.
        """
        from mtlfalsify.mining import mine

        return mine(self, traces, fixed=fixed, tolerance=tolerance, grid=grid)

    def _require_values(self) -> None:
        """Raise a located :class:`SpecSemanticError` if a parameter has no value."""
        params = self._declared()
        if not params:
            return
        first = next(iter(params.values()))
        span = first_use(self.formula, first.name)
        names = ", ".join(f"'{name}'" for name in params)
        plural = "s" if len(params) > 1 else ""
        raise self._located(
            f"spec '{self.name}' has parameter{plural} {names} without a value; find the "
            f"tightest value with 'mtlfalsify mine {self.path} TRACE...', or bind one with "
            f"--param {first.name}=VALUE (check, monitor) or Spec.bind({first.name}=...)",
            span,
            None,
        )

    def _located(self, message: str, span: Span | None, expected: str | None) -> SpecError:
        """A :class:`SpecSemanticError` at ``span`` of this spec's file (quoting its line)."""
        line = span.line if span else None
        lines = None if self.source is None else self.source.split("\n")
        source_line = None
        if lines is not None and line is not None and 1 <= line <= len(lines):
            source_line = lines[line - 1].removesuffix("\r")
        return SpecSemanticError(
            message,
            path=self.path,
            line=line,
            column=span.column if span else None,
            source_line=source_line,
            expected=expected,
        )

    def check_signals(self, trace: Trace) -> None:
        """Raise :class:`TraceError` unless ``trace`` has every signal the formula reads.

        The message suggests the closest trace signal, or else the closest ``let``/``const``
        of the spec file (a misspelt definition is read as a signal name).

        Raises:
            SpecSemanticError: The spec has a parameter without a value (see :meth:`bind`).
        """
        self._require_values()
        if not isinstance(trace, Trace):
            raise TypeError(f"expected a mtlfalsify.Trace, got {type(trace).__name__}")
        for name in sorted(self.signals - set(trace.names)):
            hint = did_you_mean(name, trace.names)
            if not hint and self.definitions:
                close = did_you_mean(name, self.definitions)
                hint = close.replace("did you mean", "did you mean the definition")
            raise TraceError(
                f"spec '{self.name}' reads signal '{name}', which the trace lacks{hint} "
                f"(signals: {', '.join(trace.names) or 'none'})",
                path=trace.path,
            )

    def robustness_signal(self, trace: Trace) -> NDArray[np.float64]:
        """rho(phi, i) at every sample i (the paper's eq. (4)): shape ``(T,)`` or ``(B, T)``."""
        self.check_signals(trace)
        with self._locating_errors(trace):
            return self.monitor.robustness_signal(trace)

    def satisfaction_signal(self, trace: Trace) -> NDArray[np.bool_]:
        """The Boolean semantics of phi at every sample: shape ``(T,)`` or ``(B, T)``."""
        self.check_signals(trace)
        with self._locating_errors(trace):
            return self.monitor.satisfaction_signal(trace)

    def robustness(self, trace: Trace) -> float | NDArray[np.float64]:
        """rho(phi, 0), the robustness at the first sample: a float, or ``(B,)`` if batched."""
        values = self.robustness_signal(trace)[..., 0]
        return float(values) if values.ndim == 0 else values

    def atom_switches(self, trace: Trace) -> int | NDArray[np.int64]:
        """How often the spec's atoms change truth value along the trace: an int, or ``(B,)``.

        ``sum over atoms a of #{i >= 1 : [a holds at i] != [a holds at i-1]}``
        (:meth:`mtlfalsify.semantics.robustness.Monitor.atom_switches`): the falsifiers'
        tie-break where the robustness is flat.
        """
        self.check_signals(trace)
        with self._locating_errors(trace):
            switches = self.monitor.atom_switches(trace)
        return int(switches) if switches.ndim == 0 else switches

    def satisfied(self, trace: Trace) -> bool | NDArray[np.bool_]:
        """Whether phi holds at the first sample: a bool, or a ``(B,)`` bool array if batched."""
        verdicts = self.satisfaction_signal(trace)[..., 0]
        return bool(verdicts) if verdicts.ndim == 0 else verdicts

    def first_violation_time(self, trace: Trace) -> float | NDArray[np.float64] | None:
        """When the spec, checked at the first sample, is first violated.

        For ``G[a,b] psi`` the first sample in the window where psi is false; for any other
        top-level operator the first sample if the spec is violated there
        (:func:`mtlfalsify.semantics.violation.first_violation_time`). None if satisfied; for a
        batched trace an array ``(B,)`` with NaN where satisfied.
        """
        self.check_signals(trace)
        with self._locating_errors(trace):
            return first_violation_time(self.formula, trace, until=self.until)

    def online(
        self, batch: int | None = None, *, until: str | None = None, block: int = 1
    ) -> OnlineMonitor:
        """A streaming monitor of this spec (:class:`mtlfalsify.online.OnlineMonitor`).

        Its verdicts, concatenated, equal :meth:`robustness_signal` of the whole stream
        exactly; see docs/online.md.

        Args:
            batch: None for one stream, or B for B streams fed in lockstep.
            until: The until/since variant (default: the spec's).
            block: :meth:`~mtlfalsify.online.OnlineMonitor.update` evaluates samples this
                many at a time (verdicts up to ``block - 1`` samples late, much less
                overhead per sample); 1 answers at every sample.

        Raises:
            ConfigError: ``until`` is not a known variant.
        """
        from mtlfalsify.online import OnlineMonitor

        # compiled offline too (signal-free sub-formulas are checked there), and its plan is
        # the online monitor's: the formula is lowered once
        variant = self.until if until is None else until
        offline = (
            self.monitor if variant == self.until else compile_formula(self.formula, until=variant)
        )
        return OnlineMonitor(offline.plan, batch=batch, until=variant, name=self.name, block=block)

    def explain(self, trace: Trace) -> Explanation:
        """Why phi has its robustness at the first sample: the critical witness and its chain.

        Robustness is built from min and max only (eq. (4)), so rho(phi, 0) is the value of
        one predicate at one sample; :func:`mtlfalsify.semantics.explain.explain` follows the
        arg-min/arg-max chain from the root to it. The trace must be unbatched.
        """
        self.check_signals(trace)
        with self._locating_errors(trace):
            return explain(self.formula, trace, until=self.until)

    @contextlib.contextmanager
    def _locating_errors(self, trace: Trace) -> Iterator[None]:
        """Add the trace's file and this spec's file to a runtime :class:`TraceError`.

        The engines know neither file: a NaN/inf that arithmetic produces (``sqrt(x)`` at
        ``x < 0``) is raised with the expression's spec line and column only.
        """
        try:
            yield
        except TraceError as error:
            if error.path is None:
                error.path = trace.path
            if error.spec_line is not None and error.spec_path is None:
                error.spec_path = self.path
            raise


def parse(
    text: str, *, name: str | None = None, path: str = "<string>", until: str = "strict"
) -> Spec:
    """Parse ``.mtl`` text and return one spec.

    Args:
        text: A single formula, or declarations with one or more ``spec NAME = ...``.
        name: Which spec to return when the text defines several (for a bare formula, the
            name it is given; default ``"spec"``).
        path: The file name shown in error messages.
        until: The until/since variant of the returned spec.

    Raises:
        SpecError: The text does not parse or resolve (located), or it defines several specs
            and ``name`` is None.
        UnknownNameError: No spec is called ``name`` (with a suggestion).
    """
    return _select(_parse_all(text, path, name or "spec", until), name, path)


def load(path: str | os.PathLike[str], *, name: str | None = None, until: str = "strict") -> Spec:
    """Read a ``.mtl`` file and return one spec (a bare formula is named after the file).

    Raises:
        SpecError: The file is unreadable, does not parse or resolve, or defines several
            specs and ``name`` is None (the message lists them).
        UnknownNameError: No spec is called ``name``.
    """
    specs = load_all(path, until=until)
    return _select(specs, name, str(path))


def load_all(path: str | os.PathLike[str], *, until: str = "strict") -> dict[str, Spec]:
    """Read a ``.mtl`` file and return every spec in it, in file order, by name.

    Raises:
        SpecError: The file is unreadable or does not parse or resolve.
    """
    return _parse_all(read_spec_text(path), str(path), Path(path).stem, until)


#: The longest spec file read (``/dev/zero`` or a trace given as the spec would otherwise be
#: read until memory runs out): 16 Mi characters, far above any hand-written spec.
MAX_SPEC_CHARACTERS = 16 * 1024 * 1024


def read_spec_text(path: str | os.PathLike[str]) -> str:
    r"""Return the text of a ``.mtl`` file; raise a :class:`SpecError` naming it if unreadable.

    Line ends are kept as written (``\r\n`` stays), so ``fmt --check`` sees them.
    """
    where = str(path)
    try:
        with open(path, encoding="utf-8", newline="") as file:
            text = file.read(MAX_SPEC_CHARACTERS + 1)
    except FileNotFoundError:
        raise SpecError("no such file", path=where) from None
    except IsADirectoryError:
        raise SpecError("is a directory, not a .mtl file", path=where) from None
    except UnicodeDecodeError:
        raise SpecError("not UTF-8 text", path=where) from None
    except OSError as exc:
        raise SpecError(f"cannot read the file: {exc.strerror or exc}", path=where) from None
    if len(text) > MAX_SPEC_CHARACTERS:
        raise SpecError(
            f"is longer than {MAX_SPEC_CHARACTERS:,} characters: not a spec file "
            "(mtlfalsify.spec.MAX_SPEC_CHARACTERS)",
            path=where,
        )
    return text


def _parse_all(text: str, path: str, default_name: str, until: str) -> dict[str, Spec]:
    module = parse_module(text, path)
    formulas = resolve_module(module, default_name=default_name)
    definitions = frozenset(
        decl.name
        for decl in module.declarations
        if isinstance(decl, (ConstDecl, LetDecl, ParamDecl))
    )
    return {
        name: Spec(
            name, formula, path=path, until=until, definitions=definitions, source=module.text
        )
        for name, formula in formulas.items()
    }


def _select(specs: dict[str, Spec], name: str | None, path: str) -> Spec:
    if name is not None:
        if name not in specs:
            raise UnknownNameError("spec", name, specs)
        return specs[name]
    if len(specs) == 1:
        return next(iter(specs.values()))
    raise SpecError(
        f"the file defines {len(specs)} specs ({', '.join(specs)}); choose one with "
        "name=... (or read them all with load_all)",
        path=path,
    )
