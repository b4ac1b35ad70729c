# Ablation of the study (issue 7, docs/results.md): FRARL on ACC with half of the training
# episodes after the warm-up on dataset scenarios (mixing_ratio 0.5) instead of all on the
# falsified pool (1.0, Algorithm 1's E <- E(x0, u)). Everything else is configs/study_base.yaml.
method: frarl
system: acc
total_steps: 1000000
warmup_steps: 200000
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
evaluation:
  every_steps: 20000
  n_scenarios: 1000
checkpoint:
  every_steps: 50000
falsification:
  every_iterations: 10
  n_scenarios: 10
  method: cross-entropy
  budget: 500
  mixing_ratio: 0.5        # the only change
