"""What the leading vehicle does: scenario sets and the sources that draw them.

- :mod:`frarl.scenarios.base`: :class:`ScenarioSet`, :class:`ScenarioSource`, mixtures.
- :mod:`frarl.scenarios.synthetic`: the calibrated synthetic naturalistic default.
- :mod:`frarl.scenarios.highd`: the HighD loader and the paper's preprocessing.
- :mod:`frarl.scenarios.random`: uniformly random leader accelerations.
- :mod:`frarl.scenarios.adversarial`: scenarios set by an adversary, and a pool of them.
"""

from frarl.scenarios.adversarial import ScenarioPool, adversarial_scenarios
from frarl.scenarios.base import MixtureSource, Scenario, ScenarioSet, ScenarioSource
from frarl.scenarios.random import RandomScenarios, random_scenarios
from frarl.scenarios.synthetic import NaturalisticModel, generate_naturalistic, naturalistic_split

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
