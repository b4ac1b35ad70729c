# FRARL on the gusty pendulum, a user env trained from a config:
#   frarl train frarl/examples/pendulum.yaml --out runs/pendulum
method: frarl
total_steps: 40000
warmup_steps: 10000
seed: 0
ppo: {n_steps: 256, batch_size: 128, n_epochs: 10, shared_network: false}
env:
  id: frarl/Pendulum-v0          # any gymnasium id; "my_pkg:MyEnv-v0" imports my_pkg first
  kwargs: {max_torque: 6.0}
  n_envs: 4
falsification:
  spec: pendulum.mtl   # a relative path is read from this file's folder
  spec_name: upright
  every_iterations: 5
  n_scenarios: 10
  budget: 200
  max_runs: 5
  mixing_ratio: 0.5
  pool_size: 50
  space:
    initial: {theta0: [-0.1, 0.1]}
    inputs:
      gust: {bounds: [-4.5, 4.5], control_points: 6, interpolation: pchip}
    horizon: 5.0
    dt: 0.05
evaluation: {every_steps: 5000, n_scenarios: 200}   # curves.csv on 200 draws of the space
checkpoint: {every_steps: 10000}                     # frarl train --resume runs/pendulum
