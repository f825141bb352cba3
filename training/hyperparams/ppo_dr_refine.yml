# PPO re-fine-tuning of realistic/dr_hold_ppo at a tenth of its learning rate (issue 24, why fine-tunes drift):
# `python -m training.train --algo ppo --env UnderactuatedPointingRealistic-v0 --init-from
# training/agents/realistic/dr_hold_ppo --critic-warmup 300000 --hyperparams training/hyperparams/ppo_dr_refine.yml
# --env-kwargs action_mode:increment observation:precision shaping_weight:1.0 shaping_gamma:0.995 hold_time:60
# hold_bonus:declared ...`. dr_hold_ppo's own run ended at its best (lr decayed linearly to 0), but every
# fine-tune that restarted from it at lr 1e-4 (ppo_dr_hold.yml) drifted 6-10 points below its start within 6M
# steps, whatever else changed. Here lr starts at 1e-5 and target_kl is 0.01 (runs/dr_refine: it drifted too, after
# 3M steps; docs/realism.md). Otherwise ppo_dr_hold.yml.
UnderactuatedPointingRealistic-v0:
  n_envs: 64
  n_timesteps: !!float 10e6
  policy: MlpPolicy
  normalize: true
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1e-5
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.01
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
