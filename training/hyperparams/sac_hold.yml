# SAC fine-tuning for success that lasts (`python -m training.train --algo sac --env UnderactuatedPointingPrecision-v0
# --init-from precision_sac --hyperparams training/hyperparams/sac_hold.yml --critic-warmup 40000 --env-kwargs
# hold_time:90 hold_bonus:declared ...`, training/README.md "Holding the criterion"): sac.yml's network, normalization and
# layout (the weights must fit), with three changes for a fine-tune.
# * ent_coef auto_0.006: the entropy coefficient starts where the shipped precision_sac ended (exp(log_ent_coef)
#   = 0.006, in its model.zip). --init-from copies the policy and critics, not log_ent_coef, and SAC's "auto" starts
#   at 1.0: 170x the shipped agent's, which in the first hold fine-tune (hold_time 60, sac.yml) flooded the
#   policy with noise (no episode reached the criterion for the first ~30k steps) and left it at 0.13-0.33.
# * learning_rate 1e-4: a smaller step from a policy whose speed (t_f) is to be kept.
# * learning_starts 1000: the first steps act at random (SB3); from a trained policy a short warm-up (with
#   --critic-warmup the frozen actor then acts while the critics learn the new reward).
# With these settings (learning_starts 5000) but no --critic-warmup the policy still collapsed at first (the
# copied critics had never valued a step inside the criterion: it was terminal): training/README.md.
UnderactuatedPointingPrecision-v0: &sac_hold
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-4
  buffer_size: 1000000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto_0.006
  policy_kwargs: "dict(net_arch=[256, 256])"

# The other registered ids: the same settings, not tuned for them.
default: *sac_hold
