"""Random scenarios: leader accelerations drawn uniformly from a range.

These are the paper's "random test scenarios" (section "Evaluation": "the acceleration of the
leading vehicle is randomly sampled in a given range").

The paper gives neither the range nor the sampling rate. Defaults here: U[-5, 5] m/s^2,
redrawn every ``hold_steps = 25`` steps (1 s, piecewise constant). Redrawing at 25 Hz would
average out: the leader's speed would then wander by only about 2.6 m/s (one standard
deviation) over 20 s, which tests nothing; 1-s holds give about 13 m/s and include full stops.
Initial leader speeds are U[15, 35] m/s and the initial gap is sampled at reset.

>>> s = random_scenarios(3, seed=1)
>>> s.lead_accel.shape, bool((abs(s.lead_accel) <= 5).all())
((3, 500), True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from frarl.car_following.scenarios.base import ScenarioSet
from mtlfalsify.errors import ConfigError


@dataclass(frozen=True)
class RandomScenarios:
    """A :class:`~frarl.car_following.scenarios.base.ScenarioSource` of random scenarios.

    Attributes:
        accel_range: (lo, hi) of the uniform leader acceleration, m/s^2.
        v_lead_range: (lo, hi) of the uniform initial leader velocity, m/s.
        hold_steps: Each drawn acceleration is held for this many steps.
        length: Sequence length in steps.
    """

    accel_range: tuple[float, float] = (-5.0, 5.0)
    v_lead_range: tuple[float, float] = (15.0, 35.0)
    hold_steps: int = 25
    length: int = 500

    def __post_init__(self) -> None:
        """Validate the ranges."""
        lo, hi = self.accel_range
        vlo, vhi = self.v_lead_range
        if not (lo <= hi and 0 <= vlo <= vhi and self.hold_steps >= 1 and self.length >= 1):
            raise ConfigError(
                f"invalid random scenarios: accel_range={self.accel_range}, "
                f"v_lead_range={self.v_lead_range}, hold_steps={self.hold_steps}, "
                f"length={self.length}"
            )

    def sample(self, n: int, rng: np.random.Generator) -> ScenarioSet:
        """Draw ``n`` scenarios: a_k = U[lo, hi] per hold block, v_lead0 = U(v_lead_range)."""
        blocks = -(-self.length // self.hold_steps)
        drawn = rng.uniform(*self.accel_range, size=(n, blocks))
        accel = np.repeat(drawn, self.hold_steps, axis=1)[:, : self.length]
        v_lead0 = rng.uniform(*self.v_lead_range, size=n)
        return ScenarioSet(accel, v_lead0, name="random")


def random_scenarios(n: int = 28_037, seed: int = 0, **options: object) -> ScenarioSet:
    """A fixed set of ``n`` random scenarios (default: as many as the paper's test split).

    Args:
        n: Number of scenarios.
        seed: Seed of ``np.random.default_rng``; the same seed gives the same set.
        **options: Fields of :class:`RandomScenarios` (accel_range, v_lead_range, ...).
    """
    return RandomScenarios(**options).sample(n, np.random.default_rng(seed))  # type: ignore[arg-type]
