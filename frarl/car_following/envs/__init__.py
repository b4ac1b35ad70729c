"""The car-following world: batched simulator, rewards, gymnasium env, SB3 VecEnv, closed loop.

- :mod:`frarl.car_following.envs.dynamics`: constants, eq. (12), the batched point-mass simulator.
- :mod:`frarl.car_following.envs.rewards`: eqs. (13) and (14).
- :mod:`frarl.car_following.envs.car_following`: the gymnasium env (``frarl/BA-v0``,
  ``frarl/ACC-v0``).
- :mod:`frarl.car_following.envs.vec_env`: a native SB3 VecEnv over the batched simulator.
- :mod:`frarl.car_following.envs.rollout`: batched policy rollouts over scenario sets (evaluation).
- :mod:`frarl.car_following.envs.closed_loop`: policy + environment as an ``mtlfalsify`` System.
"""
