"""Falsification: search spaces, batched systems, and falsifiers that minimise robustness.

``falsify(system, spec, space, method=..., budget=..., seed=...)`` runs one search; the
falsifiers (``uniform``, ``montecarlo``, ``cross-entropy`` and plugins) share the ask/tell
protocol of :class:`Falsifier`.

The package itself is callable and forwards to :func:`falsify`, so ``mtlfalsify.falsify(system,
spec, space)`` works whether ``mtlfalsify.falsify`` names this package or the function.
"""

import sys
import types
from typing import Any

from mtlfalsify.falsify.adapters import CallableSystem
from mtlfalsify.falsify.base import FalsificationResult, Falsifier, RoundRecord
from mtlfalsify.falsify.candidates import CandidateLog, RoundCandidates
from mtlfalsify.falsify.cross_entropy import CrossEntropy
from mtlfalsify.falsify.montecarlo import SimulatedAnnealing
from mtlfalsify.falsify.registry import available_falsifiers, get_falsifier, make_falsifier
from mtlfalsify.falsify.run import falsify, prepare_falsifier
from mtlfalsify.falsify.space import InputSignal, SearchSpace
from mtlfalsify.falsify.system import System
from mtlfalsify.falsify.uniform import UniformRandom

__all__ = [
    "CallableSystem",
    "CandidateLog",
    "CrossEntropy",
    "FalsificationResult",
    "Falsifier",
    "InputSignal",
    "RoundCandidates",
    "RoundRecord",
    "SearchSpace",
    "SimulatedAnnealing",
    "System",
    "UniformRandom",
    "available_falsifiers",
    "falsify",
    "get_falsifier",
    "make_falsifier",
    "prepare_falsifier",
]


class _CallablePackage(types.ModuleType):
    """This package's module type: calling the package calls :func:`falsify`."""

    def __call__(
        self, *args: Any, **kwargs: Any
    ) -> FalsificationResult | list[FalsificationResult]:
        result: FalsificationResult | list[FalsificationResult] = falsify(*args, **kwargs)
        return result


sys.modules[__name__].__class__ = _CallablePackage
