# PPO fine-tuning of the domain-randomized precision agent to hold the paper's criterion
# (`python -m training.train --algo ppo --env UnderactuatedPointingRealistic-v0 --init-from
# realistic/dr_precision_ppo --hyperparams training/hyperparams/ppo_dr_hold.yml --env-kwargs
# action_mode:increment observation:precision shaping_weight:1.0 shaping_gamma:0.995 hold_time:60
# hold_bonus:declared ...`): the network and rollout layout of ppo.yml (the weights must fit).
# The learning rate decays linearly to 0 (the from-scratch run's evaluations drifted from 96 % to 71 %
# at a constant 3e-4; a fine-tune should not walk away from where it started) and target_kl stops an
# update's epochs early when the policy moves too far (the copied critic has not seen the hold's reward).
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
  learning_rate: lin_1e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.05
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
