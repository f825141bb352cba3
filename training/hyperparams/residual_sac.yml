# Residual SAC (training.residual), see residual_ppo.yml. ent_coef starts at 0.1 instead of 1 so early
# exploration does not drown the analytic action.
UnderactuatedPointing-v0: &residual_sac
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  vec_env_wrapper:
    - training.residual.ResidualVecEnvWrapper:
        residual_scale: 0.2
        gate_deg: 5.0              # no agent authority within 5 deg of the target, full beyond 10 (training.residual)
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto_0.1
  policy_kwargs: "dict(net_arch=[256, 256])"

UnderactuatedPointingRandomTarget-v0: *residual_sac
UnderactuatedPointingRestToRest-v0: *residual_sac
UnderactuatedPointingRandomized-v0: *residual_sac
UnderactuatedPointingRealistic-v0: *residual_sac
UnderactuatedPointingPrecision-v0: *residual_sac
