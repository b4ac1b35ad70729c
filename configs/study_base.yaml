# Study base config (issue 7): the paper's protocol ("Baseline Model" section) shared by every
# cell of the grid; `python -m studies.study` replaces system, method and seed per cell. Every key
# not written here keeps the default of frarl.training.config (each run writes all of them).
# total_steps: 1,000,000 as configs/{ba,acc}_*.yaml (the paper gives no T; see docs/results.md).
method: frarl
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
falsification:
  every_iterations: 10     # falsify after every 10 PPO iterations past the warm-up
  n_scenarios: 10          # falsifying scenarios collected per round
  method: cross-entropy
  budget: 500              # simulations per falsifier run
  mixing_ratio: 1.0        # Algorithm 1: E <- E(x0, u), episodes pick falsified scenarios
