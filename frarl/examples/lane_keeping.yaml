# FRARL on lane keeping under curvature and crosswind, a user env trained from a config:
#   frarl train frarl/examples/lane_keeping.yaml --out runs/lane_keeping
method: frarl
total_steps: 40000
warmup_steps: 10000
seed: 0
ppo: {n_steps: 256, batch_size: 128, n_epochs: 10, shared_network: false}
env:
  id: frarl/LaneKeeping-v0       # any gymnasium id; "my_pkg:MyEnv-v0" imports my_pkg first
  kwargs: {max_steer: 0.1}
  n_envs: 4
falsification:
  spec: lane_keeping.mtl   # a relative path is read from this file's folder
  spec_name: in_lane
  every_iterations: 5
  n_scenarios: 10
  budget: 200
  max_runs: 5
  mixing_ratio: 0.5
  pool_size: 50
  methods: [cross-entropy, cma, uniform]   # the portfolio, one falsifier per round in turn
  schedule: round-robin
  space:
    initial: {offset0: [-0.3, 0.3], heading0: [-0.02, 0.02]}
    inputs:
      curvature: {bounds: [-0.02, 0.02], control_points: 8, interpolation: pchip}
      wind: {bounds: [-20.0, 20.0], control_points: 8, interpolation: pchip}
    horizon: 10.0
    dt: 0.1
evaluation: {every_steps: 5000, n_scenarios: 200}   # curves.csv on 200 draws of the space
checkpoint: {every_steps: 10000}                     # frarl train --resume runs/lane_keeping
