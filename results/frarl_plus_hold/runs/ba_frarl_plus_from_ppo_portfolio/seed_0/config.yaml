method: frarl
system: ba
total_steps: 1000000
warmup_steps: 0
seed: 0
tensorboard: false
ppo:
  learning_rate: 0.0003
  n_steps: 128
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  hidden_sizes:
  - 64
  - 64
  activation: tanh
  shared_network: true
  log_std_init: 0.0
  ortho_init: true
  normalize_advantage: true
  device: cpu
  log_std_final: null
env:
  n_envs: 16
  id: null
  kwargs: {}
  scenarios: synthetic
  highd_path: null
  n_trajectories: null
  data_seed: 0
  safe_distance_weight: 0.02
  action_rate_weight: 0.005
  keep_up_bonus: 0.005
  standstill: hold
rarl:
  protagonist_iterations: 10
  adversary_iterations: 1
  accel_bounds:
  - -10.0
  - 3.0
falsification:
  every_iterations: 5
  n_scenarios: 10
  method: cross-entropy
  budget: 500
  max_runs: 4
  spec: null
  spec_name: safety
  mixing_ratio: 0.5
  pool_size: 200
  seed: 0
  space: null
  options: null
  replay_worst: 10
  perturbations: 20
  perturbation_scale: 0.05
  certify_rounds: 4
  certify_min_steps: 0
  methods:
  - cross-entropy
  - cma
  schedule: round-robin
  control_points: 11
  interpolation: pchip
  accel_bounds:
  - -10.0
  - 3.0
  gap_bounds:
  - 0.0
  - 40.0
  velocity_bounds:
  - 10.0
  - 40.0
  spaces:
  - train
  - rich
evaluation:
  every_steps: 25000
  n_scenarios: 1000
  seed: 0
checkpoint:
  every_steps: 50000
  keep: 2
init_model: results/study/runs/ba_ppo/seed_{seed}/model.zip
