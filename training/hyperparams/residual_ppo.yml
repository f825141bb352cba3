# Residual PPO (training.residual): the env receives clip(a_analytic + s * a_agent, -1, 1), s = residual_scale * clip(error / gate_deg - 1, 0, 1).
# vec_env_wrapper is the zoo's key for a VecEnvWrapper applied under VecNormalize, so this file also
# works with `python -m rl_zoo3.train --algo ppo --conf-file training/hyperparams/residual_ppo.yml`.
# training.train accepts only this wrapper there. Same settings as ppo.yml except the wrapper, a
# smaller initial action noise (the analytic controller already succeeds; large noise at the end of
# a maneuver would keep the rates above the 0.01 deg/s criterion) and fewer steps.
UnderactuatedPointing-v0: &residual_ppo
  n_envs: 64
  n_timesteps: !!float 1e7
  policy: MlpPolicy
  normalize: true
  vec_env_wrapper:
    - training.residual.ResidualVecEnvWrapper:
        residual_scale: 0.2
        gate_deg: 5.0              # no agent authority within 5 deg of the target, full beyond 10 (training.residual)
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"

UnderactuatedPointingRandomTarget-v0: *residual_ppo
UnderactuatedPointingRestToRest-v0: *residual_ppo
UnderactuatedPointingRandomized-v0: *residual_ppo
UnderactuatedPointingRealistic-v0: *residual_ppo
UnderactuatedPointingPrecision-v0: *residual_ppo
