# Issue 26 item 2, phase 4: a phase-3 run (configs/study_acc_frarl_plus_portfolio_phase3.yaml) whose
# certificate did not fire within its 200,000 steps trains one more phase of at most 200,000
# steps with the same recipe from its final policy (the certificate as a stopping rule over
# phases, as round 4's configs/study_acc_frarl_plus_from_ppo_phase2.yaml).
method: frarl
system: acc
init_model: results/frarl_plus_hold/runs/acc_frarl_plus_portfolio_phase3/seed_{seed}/model.zip
total_steps: 200000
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
