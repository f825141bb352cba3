# PPO fine-tuning of a behaviour-cloned network (issue 23; `python -m training.imitation.bc` writes an SB3
# PPO agent folder, 256x256 tanh actor): `python -m training.train --algo ppo --init-from CLONE
# --init-log-std -5 --critic-warmup 500000 --freeze-stats --hyperparams
# training/hyperparams/ppo_bc_finetune.yml --env-kwargs action_mode:torque control_period:0.1
# observation:precision hold_time:60 hold_bonus:declared shaping_weight:1.0 shaping_gamma:0.999
# success_bonus:100 ...` (training/README.md, "RL fine-tuning of the clone"). The network must be the
# clone's. Why each setting: the clone's value net was never trained (--critic-warmup: the actor stays
# frozen while it learns); its hold needs torques of ~1e-5 g_max, and PPO's exploration breaks it at
# std 0.05 (log_std -3: 40 % of 20 starts held, -5: 100 %); at std 0.0067 the policy ratio is so
# sensitive to the mean that lr 1e-5 or more wrecks the hold in the first updates (100 -> 38-49 %), 3e-6
# with target_kl 0.01 does not; gamma 0.999 (100 s at 0.1 s) so that the 60 s hold's declared bonus is
# in the horizon; gae_lambda 0.99 because the critic cannot see the hold timer (at 0.95 the advantage of
# an action that ends a hold leans on a value that cannot tell; with time_penalty 1.0 the hold fell to
# 47 % at 0.95 and stayed at 93-100 % from 1M steps on at 0.99). 200 starts: 99.0 % held at 4.19x
# t_opt with seed 0, 93.0 % at 3.88x with seed 1 (the clone: 97.0 % at 3.77x): no faster, the hold within noise.
UnderactuatedPointing-v0:
  n_envs: 32
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 2048
  n_epochs: 5
  gamma: 0.999
  gae_lambda: 0.99
  learning_rate: !!float 3e-6
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.01
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.Tanh, log_std_init=-5.0)"
