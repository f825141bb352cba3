# Tiny PPO hyperparameters for fast training tests (tests/test_training*.py).
UnderactuatedPointing-v0:
  n_envs: 4
  n_timesteps: 256
  policy: MlpPolicy
  normalize: true
  n_steps: 32
  batch_size: 64
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16])"
