"""Uniform random sampling of the search space: the baseline every guided falsifier must beat."""

from __future__ import annotations

from mtlfalsify.errors import ConfigError
from mtlfalsify.falsify.base import Falsifier, FloatArray, Seed, check_told


class UniformRandom(Falsifier):
    """Independent uniform samples of [0, 1]^d; robustness feedback is ignored.

    Args:
        samples: Points per round (one batched simulation call).
        seed: See :class:`~mtlfalsify.falsify.base.Falsifier`.
    """

    name = "uniform"

    def __init__(self, *, samples: int = 50, seed: Seed = 0) -> None:
        super().__init__(seed=seed)
        self.samples = samples

    @property
    def batch_size(self) -> int:
        """Points per round: ``samples``."""
        return self.samples

    def _start(self) -> None:
        if not isinstance(self.samples, int) or self.samples < 1:
            raise ConfigError(f"uniform: samples must be a positive integer, got {self.samples!r}")

    def ask(self, n: int) -> FloatArray:
        """``n`` i.i.d. points, uniform on [0, 1]^d."""
        return self.rng.random((n, self.dim))

    def tell(self, points: FloatArray, robustness: FloatArray) -> None:
        """Validate the feedback; uniform sampling does not use it."""
        check_told(points, robustness, self.dim)
