# PPO fine-tuning from a trained pure PPO model (`python -m training.train --algo ppo --init-from ppo
# --hyperparams training/hyperparams/ppo_finetune.yml --init-log-std -6 ...`): the same network and
# rollout layout as ppo.yml (the weights must fit). The paper's criterion (|w| < 0.01 deg/s) needs
# wheel-momentum commands accurate to ~1e-3 of h_max, far below the shipped agent's exploration noise
# (std 0.02-0.04): pass --init-log-std to shrink it. With a std of ~1e-3 the policy ratio is very
# sensitive to the mean: at lr 1e-4 one update moved the mean by ~1 std (approx_kl 0.5-100, clip fraction
# 0.8-0.95), hence the ~3x smaller rate (3e-5) and target_kl (stops an update's epochs early). A curriculum with this file
# (training/README.md, "What did not work") did not reach the paper's criterion.
UnderactuatedPointing-v0: &ppo
  n_envs: 64
  n_timesteps: !!float 5e6
  policy: MlpPolicy
  normalize: true
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.05
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"

UnderactuatedPointingRandomTarget-v0: *ppo
UnderactuatedPointingRestToRest-v0: *ppo
UnderactuatedPointingRandomized-v0: *ppo
UnderactuatedPointingRealistic-v0: *ppo
UnderactuatedPointingPrecision-v0: *ppo
