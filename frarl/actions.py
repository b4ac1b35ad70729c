"""Normalised actions onto physical bounds: the one map the envs and RARL's adversary share."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def action_to_bounds(action: ArrayLike, bounds: tuple[float, float]) -> NDArray[np.float64]:
    """Map a normalised action u in [-1, 1] onto ``bounds = (lo, hi)`` with ``lo <= 0 <= hi``.

    Piecewise linear with 0 -> 0: ``u * hi`` for u >= 0 and ``-u * lo`` for u < 0 (u clipped to
    [-1, 1] first), so a zero-mean policy leaves the quantity at 0 whatever the bounds, and
    u = -1, +1 are the bounds.
    """
    u = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    lo, hi = bounds
    return np.where(u >= 0.0, u * hi, -u * lo)
