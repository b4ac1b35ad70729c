"""Worked examples of FRARL on environments that are not car following.

- :mod:`frarl.examples.pendulum`: an inverted pendulum holding upright in torque gusts
  (``frarl/Pendulum-v0``), with its spec ``pendulum.mtl`` and config ``pendulum.yaml``.
- :mod:`frarl.examples.lane_keeping`: a car keeping its lane on a bending road in a crosswind
  (``frarl/LaneKeeping-v0``), with ``lane_keeping.mtl`` and ``lane_keeping.yaml``.
"""
