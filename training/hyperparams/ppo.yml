# PPO hyperparameters in rl-baselines3-zoo's format, keyed by env id. Read with yaml.safe_load by
# `python -m training.train --algo ppo` and by `python -m rl_zoo3.train --algo ppo --conf-file <this file>`.
# PyYAML reads 3e-4 as a string: exponent notation needs !!float. Strings such as policy_kwargs are parsed
# by training.config.safe_literal (literals, dict(...), nn.<Activation>), never eval'd by training.train.
#
# Throughput on the 2-core machine (torch 1 thread): 64 envs (from 64 copies the native vector env steps
# in parallel) x 128 steps per update with a 64x64 MLP keep env stepping under 10 % of wall time at
# ~20,000 FPS; a 256x256 MLP is ~10x slower here.
UnderactuatedPointing-v0: &ppo
  n_envs: 64
  n_timesteps: !!float 2e7
  policy: MlpPolicy
  normalize: true            # observations and rewards (VecNormalize, reward scaling with gamma below)
  n_steps: 128               # 64 x 128 = 8192 transitions per update, 2 minibatches of 4096
  batch_size: 4096
  n_epochs: 10
  gamma: 0.995               # 200-step (100 s) horizon: maneuvers last 250-650 s at 0.5 s per step
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"

# UnderactuatedPointingPrecision-v0 (increment actions, precision observation, log-potential shaping): the same
# settings. The shipped precision_ppo (seed 2) met the paper's criterion on >= 99 % of its evaluation starts after
# 1.5M steps (54 s); seed 0 never did (training/README.md, the ablation).
UnderactuatedPointingPrecision-v0:
  <<: *ppo
  n_timesteps: !!float 3e7

# The other registered ids: the same settings, not tuned for them.
UnderactuatedPointingRandomTarget-v0: *ppo
UnderactuatedPointingRestToRest-v0: *ppo
UnderactuatedPointingRandomized-v0: *ppo
UnderactuatedPointingRealistic-v0: *ppo
