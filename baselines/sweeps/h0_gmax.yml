# t_f over residual momentum H0 x torque limit g_max at the paper's target (lambda = 20 deg, alpha = 30 deg),
# the analytic controller with the paper's gains: the Table 1 cases are the cross through the middle.
#   python -m baselines.sweep baselines/sweeps/h0_gmax.yml --out results/sweeps/h0_gmax
name: h0_gmax
design: grid
runs: 400
seed: 0
common_starts: true      # the same uniform draws at every point (scaled by its H0): smoother maps
chunk_runs: 100
parameters:
  residual_momentum: {linspace: [0.425, 1.275, 5]}
  max_torque: {linspace: [0.025, 0.075, 5]}
plots: [[residual_momentum, max_torque]]
