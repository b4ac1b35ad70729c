"""What the leading vehicle does: scenario sets and the sources that draw them.

- :mod:`frarl.car_following.scenarios.base`: :class:`ScenarioSet`, :class:`ScenarioSource`,
  mixtures.
- :mod:`frarl.car_following.scenarios.synthetic`: the calibrated synthetic naturalistic default.
- :mod:`frarl.car_following.scenarios.highd`: the HighD loader and the paper's preprocessing.
- :mod:`frarl.car_following.scenarios.random`: uniformly random leader accelerations.
- :mod:`frarl.car_following.scenarios.adversarial`: scenarios set by an adversary, and a pool of
  them.
"""

from frarl.car_following.scenarios.adversarial import ScenarioPool, adversarial_scenarios
from frarl.car_following.scenarios.base import MixtureSource, Scenario, ScenarioSet, ScenarioSource
from frarl.car_following.scenarios.random import RandomScenarios, random_scenarios
from frarl.car_following.scenarios.synthetic import (
    NaturalisticModel,
    generate_naturalistic,
    naturalistic_split,
)

__all__ = [
    "MixtureSource",
    "NaturalisticModel",
    "RandomScenarios",
    "Scenario",
    "ScenarioPool",
    "ScenarioSet",
    "ScenarioSource",
    "adversarial_scenarios",
    "generate_naturalistic",
    "naturalistic_split",
    "random_scenarios",
]
