"""The car-following client of frarl: the paper's braking assistance and adaptive cruise control.

One client of the generic core (``frarl`` without this package), as the pendulum example
(:mod:`frarl.examples`) is another: it builds on the core's public API and the core imports
nothing from it (``tests/frarl/test_core_isolation.py``).

- :mod:`frarl.car_following.envs`: the batched simulator, rewards (eqs. 13-14), gymnasium env,
  native SB3 VecEnv, closed loops, online monitors.
- :mod:`frarl.car_following.scenarios`: scenario sets (synthetic, HighD, random, held-out).
- :mod:`frarl.car_following.evaluation`: ``evaluate(policy, scenarios)``, the paper's metrics.
- :mod:`frarl.car_following.shield`: the safety-shield baseline.
- :mod:`frarl.car_following.training`: the study's runs (``system: ba|acc``), a specialisation
  of the core's trainer (:class:`frarl.training.trainer.Trainer`).
"""
