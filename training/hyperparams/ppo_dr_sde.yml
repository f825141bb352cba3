# PPO fine-tuning of realistic/dr_hold_ppo with state-dependent exploration (gSDE), against parking (issue 24):
# `python -m training.train --algo ppo --env UnderactuatedPointingRealistic-v0 --init-from
# training/agents/realistic/dr_hold_ppo --init-log-std -4.3 --critic-warmup 300000 --hyperparams
# training/hyperparams/ppo_dr_sde.yml --env-kwargs action_mode:increment observation:precision shaping_weight:1.0
# shaping_gamma:0.995 hold_time:60 hold_bonus:declared ...`. The agents park because they creep: at rest a few
# degrees off, the network outputs |a| ~ 0.03, which the increment mode's cube makes 3e-5 of full scale, and
# exploration noise drawn afresh every step (std 0.05) averages out before it moves the attitude. gSDE's noise is
# a linear map of the last hidden layer, drawn once per rollout (sde_sample_freq -1: 128 steps, 64 s), so nearby
# states get the same push for a minute; exp(-4.3) per latent feature is ~0.07 per action for 64 tanh features.
# Otherwise ppo_dr_hold.yml (its network, so that the weights fit).
UnderactuatedPointingRealistic-v0:
  n_envs: 64
  n_timesteps: !!float 6e6
  policy: MlpPolicy
  normalize: true
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.05
  use_sde: true
  sde_sample_freq: -1
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
