"""Adapters that make a per-sample simulator a batched :class:`~mtlfalsify.falsify.system.System`.

Most existing simulators run one trajectory per call. :class:`CallableSystem` wraps such a
callable ``simulate_one(x0, inputs, times)``, where ``x0`` maps names to floats and ``inputs``
names to ``(T,)`` arrays, and which returns a :class:`~mtlfalsify.trace.Trace` or a mapping
name -> ``(T,)``. It loops over the batch, or spreads it over a process pool (``workers``),
and stacks the results into one batched trace.

>>> import numpy as np
>>> def one(x0, inputs, times):
...     return {"y": x0["a"] + inputs["u"]}
>>> system = CallableSystem(one)
>>> trace = system.simulate({"a": np.array([0.0, 1.0])}, {"u": np.ones((2, 3))}, np.arange(3.0))
>>> trace["y"].tolist()
[[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import FloatArray
from mtlfalsify.trace import Trace

SimulateOne = Callable[[dict[str, float], dict[str, FloatArray], FloatArray], Any]


class CallableSystem:
    """A batched System from a per-sample callable (module docstring).

    Args:
        simulate_one: The per-sample simulator; with ``workers`` it must be picklable (a
            module-level function or an instance of a module-level class).
        workers: None or 1: run in this process, one sample after the other; ``k > 1``: a
            pool of ``k`` processes; 0: one process per CPU core.

    Use as a context manager (or call :meth:`close`) to shut the pool down.
    """

    def __init__(self, simulate_one: SimulateOne, *, workers: int | None = None) -> None:
        if not callable(simulate_one):
            raise ConfigError("CallableSystem needs a callable simulate_one(x0, inputs, times)")
        if workers is not None and (not isinstance(workers, int) or workers < 0):
            raise ConfigError(f"workers must be None or an integer >= 0, got {workers!r}")
        self.simulate_one = simulate_one
        self.workers = workers
        self._pool: Executor | None = None

    def __enter__(self) -> CallableSystem:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Shut the process pool down (a later ``simulate`` starts a new one)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def simulate(
        self,
        x0: Mapping[str, FloatArray],
        inputs: Mapping[str, FloatArray],
        times: FloatArray,
    ) -> Trace:
        """Run ``simulate_one`` on each of the B samples and stack the traces ``(B, T)``."""
        times = np.asarray(times, dtype=np.float64)
        sizes = {np.shape(v)[0] for v in (*x0.values(), *inputs.values())}
        if len(sizes) != 1:
            raise ConfigError(f"x0 and inputs disagree on the batch size: {sorted(sizes)}")
        batch = sizes.pop()
        samples = [
            (
                {k: float(v[b]) for k, v in x0.items()},
                {k: np.asarray(v[b], dtype=np.float64) for k, v in inputs.items()},
                times,
            )
            for b in range(batch)
        ]
        if self.workers in (None, 1):
            results = [self.simulate_one(*s) for s in samples]
        else:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(max_workers=self.workers or os.cpu_count())
            chunk = max(1, batch // (4 * (self.workers or os.cpu_count() or 1)))
            results = list(
                self._pool.map(_call, [self.simulate_one] * batch, samples, chunksize=chunk)
            )
        return _stack(results, times)


def _call(function: SimulateOne, sample: tuple[Any, Any, Any]) -> Any:
    return function(*sample)


def _stack(results: list[Any], times: FloatArray) -> Trace:
    """Stack per-sample results (Trace or mapping) into one batched Trace."""
    names: tuple[str, ...] | None = None
    columns: dict[str, list[FloatArray]] = {}
    for b, result in enumerate(results):
        if isinstance(result, Trace) and result.is_batched:
            raise ConfigError(f"simulate_one returned a batched trace for sample {b}")
        if not isinstance(result, Mapping):
            raise ConfigError(
                f"simulate_one must return a Trace or a mapping, got {type(result).__name__}"
            )
        if names is None:
            names = tuple(result)
        elif set(result) != set(names):
            raise ConfigError(
                f"sample {b} returned signals {sorted(result)}, sample 0 {sorted(names)}"
            )
        for name in names:
            columns.setdefault(name, []).append(np.asarray(result[name], dtype=np.float64))
    return Trace(times, {name: np.stack(values) for name, values in columns.items()})
