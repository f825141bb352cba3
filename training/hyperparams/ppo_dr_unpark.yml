# PPO fine-tuning of realistic/dr_hold_ppo against parking (issue 24): `python -m training.train --algo ppo
# --env UnderactuatedPointingRealistic-v0 --init-from training/agents/realistic/dr_hold_ppo --init-log-std -3
# --critic-warmup 300000 --hyperparams training/hyperparams/ppo_dr_unpark.yml --env-kwargs action_mode:increment
# observation:precision shaping_weight:1.0 shaping_gamma:0.999 hold_time:60 hold_bonus:declared
# success_bonus:100 time_penalty:1.0 ...`. The agents of ppo_dr_hold.yml park on 4-13 % of the starts: at rest
# 0.3-2.6 deg from the target, where gamma 0.995 (a 100 s horizon at 0.5 s) sees the 60 s hold's bonus at 0.74
# and the time penalty of 0.1 a step costs less than a move that first raises the error. Here every step
# parked costs 1.0, the bonus is 100, and gamma 0.999 / lambda 0.99 (the behaviour-clone fine-tune's finding,
# ppo_bc_finetune.yml: with 0.95 a strong time penalty traded the hold away) look past the hold; the critic
# relearns the new returns while the actor is frozen (--critic-warmup), and the learning rate is 3x lower.
UnderactuatedPointingRealistic-v0:
  n_envs: 64
  n_timesteps: !!float 6e6
  policy: MlpPolicy
  normalize: true
  n_steps: 128
  batch_size: 4096
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.99
  learning_rate: lin_3e-5
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
