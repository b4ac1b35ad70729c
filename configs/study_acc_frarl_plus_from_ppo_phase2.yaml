# Issue 12, round 4: the certificate as a stopping rule over phases (as round 3 on ACC). A FRARL+ from PPO run whose certificate did not fire within its 600,000 steps (seeds 0 and 4) trains one more phase of at most 200,000 steps with the same recipe from its final policy.
method: frarl
system: acc
init_model: results/frarl_plus_hold/runs/acc_frarl_plus_from_ppo/seed_{seed}/model.zip
total_steps: 200000
warmup_steps: 0          # the policy is already trained: falsify from the first boundary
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
  safe_distance_weight: 0.02   # (c) dense safe-distance robustness term
  action_rate_weight: 0.005   # (g) smoothness: a full swing -10 -> +10 m/s^2 costs 0.005
  keep_up_bonus: 0.005         # (i) +0.005 per step that eq. (14) rewards with 0 (about 10x its slow-step cost)
  standstill: hold             # (h) the brakes hold the ego at v = 0 (a real car)
evaluation:
  every_steps: 25000
  n_scenarios: 1000
checkpoint:
  every_steps: 50000
falsification:
  every_iterations: 5      # twice the paper's rate
  n_scenarios: 10
  method: cross-entropy
  budget: 500
  max_runs: 4              # a round that cannot break the policy stops after 2000 simulations
  spaces: [train, rich]    # (a) the training space and the rich one, in turn
  pool_size: 200           # (b) a growing curriculum instead of the last round's 10
  replay_worst: 10         # (b) the 10 worst counterexamples are played twice as often
  perturbations: 20        # (b) plus 20 neighbours of them
  perturbation_scale: 0.05
  mixing_ratio: 0.5        # half the episodes from the data set (nominal driving)
  certify_rounds: 4        # (e) stop once 4 rounds in a row (2 per space) find nothing
  certify_min_steps: 0      # the policy has trained: the certificate may fire at once
