# BA with PPO: the paper's protocol ("Baseline Model" section). Every key not written
# here keeps the default of frarl.training.config (printed in full in each run's config.yaml).
method: ppo
system: ba
total_steps: 1000000
warmup_steps: 200000   # t_f: no adversary before this step (paper: 200,000)
seed: 0
ppo:
  learning_rate: 3.0e-4
  n_steps: 128          # x 16 envs = 2048 steps per iteration (Baselines' nsteps default)
  batch_size: 128       # the paper's batch size (SB3 minibatch)
  n_epochs: 4           # Baselines' noptepochs default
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
