# Tiny SAC hyperparameters for fast training tests (tests/test_training*.py).
UnderactuatedPointing-v0:
  n_envs: 2
  n_timesteps: 200
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  buffer_size: 1000
  learning_starts: 50
  batch_size: 32
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[16])"
