# The main job's PPO run (python -m frarl.demo): BA, a short run on the built-in synthetic data.
# Same hyper-parameters as ba_ppo.yaml; only the length and the evaluation cadence are smaller.
method: ppo
system: ba
total_steps: 200000
warmup_steps: 40000
seed: 0
evaluation:
  every_steps: 10240     # learning-curve point every 5 PPO iterations
  n_scenarios: 500
checkpoint:
  every_steps: 50000
