"""The black-box system a falsifier attacks, with batched simulation.

A :class:`System` maps a batch of initial states and input signals to a batched
:class:`~mtlfalsify.trace.Trace`. Batching is the contract, not an optimisation: falsifiers
propose whole populations and simulate them in one call, so a vectorised simulator (numpy over
the batch) pays Python overhead once per population, not once per candidate.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from mtlfalsify.trace import Trace

FloatArray = NDArray[np.float64]


@runtime_checkable
class System(Protocol):
    """A simulator with batched initial states and inputs.

    ``simulate`` receives ``x0`` as name -> array of shape ``(B,)``, ``inputs`` as
    name -> array of shape ``(B, T)`` sampled at ``times`` (shape ``(T,)``), and returns a
    batched :class:`Trace` over the same ``times`` whose signals have shape ``(B, T)``.
    """

    def simulate(
        self,
        x0: Mapping[str, FloatArray],
        inputs: Mapping[str, FloatArray],
        times: FloatArray,
    ) -> Trace:
        """Simulate B runs; see the class docstring for shapes."""
        ...
