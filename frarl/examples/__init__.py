"""Worked examples of FRARL on environments that are not car following.

- :mod:`frarl.examples.pendulum`: an inverted pendulum holding upright in torque gusts
  (``frarl/Pendulum-v0``), with its spec ``pendulum.mtl`` and config ``pendulum.yaml``.
- :mod:`frarl.examples.lane_keeping`: a car keeping its lane on a bending road in a crosswind
  (``frarl/LaneKeeping-v0``), with ``lane_keeping.mtl`` and ``lane_keeping.yaml``.
- :mod:`frarl.examples.quadrotor`: a quadrotor holding station in gusty wind
  (``frarl/Quadrotor-v0``), with ``quadrotor.mtl`` and ``quadrotor.yaml``.
- :mod:`frarl.examples.disturbances`: the Dryden turbulence and ``1 - cos`` gusts both wind
  domains draw their scenarios from.
"""
