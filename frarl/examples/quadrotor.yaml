# FRARL on quadrotor station keeping in gusty wind, a user env trained from a config:
#   frarl train frarl/examples/quadrotor.yaml --out runs/quadrotor
method: frarl
total_steps: 40000
warmup_steps: 10000
seed: 0
ppo: {n_steps: 256, batch_size: 128, n_epochs: 10, shared_network: false}
env:
  id: frarl/Quadrotor-v0         # any gymnasium id; "my_pkg:MyEnv-v0" imports my_pkg first
  n_envs: 4
falsification:
  spec: quadrotor.mtl   # a relative path is read from this file's folder
  spec_name: on_station
  every_iterations: 5
  n_scenarios: 10
  budget: 200
  max_runs: 5
  mixing_ratio: 0.5
  pool_size: 50
  methods: [cross-entropy, cma, uniform]   # the portfolio, one falsifier per round in turn
  schedule: round-robin
  space:
    initial: {x0: [-0.2, 0.2], z0: [-0.1, 0.1]}
    inputs:
      wind: {bounds: [-12.0, 12.0], control_points: 8, interpolation: pchip}
      updraft: {bounds: [-3.0, 3.0], control_points: 8, interpolation: pchip}
    horizon: 5.0
    dt: 0.05
evaluation: {every_steps: 5000, n_scenarios: 200}   # curves.csv on 200 draws of the space
checkpoint: {every_steps: 10000}                     # frarl train --resume runs/quadrotor
