# Issue 26 item 2, BA, phase 2: a run of study_ba_frarl_plus_from_ppo_portfolio.yaml whose
# certificate had not fired in its 1,000,000 steps trains one more phase from its final policy
# (the stopping rule of rounds 3-5), the same recipe and certificate.
method: frarl
system: ba
init_model: results/frarl_plus_hold/runs/ba_frarl_plus_from_ppo_portfolio/seed_{seed}/model.zip
total_steps: 1000000
warmup_steps: 0
seed: 0
ppo:
  learning_rate: 3.0e-4
  n_steps: 128
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  hidden_sizes: [64, 64]
  activation: tanh
  shared_network: true
env:
  n_envs: 16
  scenarios: synthetic
  safe_distance_weight: 0.02
  action_rate_weight: 0.005
  keep_up_bonus: 0.005
  standstill: hold
evaluation:
  every_steps: 25000
  n_scenarios: 1000
checkpoint:
  every_steps: 50000
falsification:
  every_iterations: 5
  n_scenarios: 10
  methods: [cross-entropy, cma]
  schedule: round-robin
  budget: 500
  max_runs: 4
  spaces: [train, rich]
  pool_size: 200
  replay_worst: 10
  perturbations: 20
  perturbation_scale: 0.05
  mixing_ratio: 0.5
  certify_rounds: 4
  certify_min_steps: 0
