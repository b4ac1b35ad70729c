# The main job's FRARL run (python -m frarl.demo): BA, a short run with a small warm-up.
# Same hyper-parameters as ba_frarl.yaml; warm-up 40,000 steps instead of the paper's 200,000,
# then a falsification round every 10 PPO iterations (20,480 steps): 8 rounds in this run.
method: frarl
system: ba
total_steps: 200000
warmup_steps: 40000
seed: 0
evaluation:
  every_steps: 10240
  n_scenarios: 500
checkpoint:
  every_steps: 50000
falsification:
  every_iterations: 10
  n_scenarios: 10
  method: cross-entropy
  budget: 300
  max_runs: 10
  mixing_ratio: 1.0
