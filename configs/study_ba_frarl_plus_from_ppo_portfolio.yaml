# Issue 26 item 2, BA: a braking assistant that keeps up. Round 3's BA policies (FRARL+
# smooth) hang back (61-77 % of the leader's speed): BA's reward (eq. 13) pays nothing for
# progress, and stopping is safe in the holding-brake world. This starts from the study's BA
# PPO policies (105 % of the leader's speed, but falsified), with ACC's round-4/5 recipe: the
# keep-up bonus, the dense safe-distance and smoothness terms, the portfolio adversary
# (cross-entropy and CMA-ES in turn over both spaces) and its certificate (4 clean rounds
# in a row end the run; at most 1,000,000 steps: a 200,000-step pilot still collided on 0.7 %
# of the test set and 20 % of the random set).
method: frarl
system: ba
init_model: results/study/runs/ba_ppo/seed_{seed}/model.zip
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
