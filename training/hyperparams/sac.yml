# SAC hyperparameters in rl-baselines3-zoo's format, keyed by env id (see ppo.yml for the conventions).
#
# CPU budget: SB3's SAC does ~75 gradient steps/s with 256x256 nets on one core here, so 8 envs and one
# gradient step per 4 transitions (train_freq 1 vector step = 8 transitions, gradient_steps 2): ~230 FPS,
# 5e5 steps in ~40 min. A replay ratio of 1 would cost 4x the wall time for the same env steps.
UnderactuatedPointing-v0: &sac
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256])"

# Precision-v0: gamma 0.995, the discount the env's shaping term is made for (shaping_gamma), so that the shaping
# leaves the optimal policy unchanged; 7.5e5 steps fit the 60 min budget at ~230 FPS.
UnderactuatedPointingPrecision-v0:
  <<: *sac
  n_timesteps: !!float 7.5e5
  gamma: 0.995

# The other registered ids: the same settings, not tuned for them.
UnderactuatedPointingRandomTarget-v0: *sac
UnderactuatedPointingRestToRest-v0: *sac
UnderactuatedPointingRandomized-v0: *sac
UnderactuatedPointingRealistic-v0: *sac
