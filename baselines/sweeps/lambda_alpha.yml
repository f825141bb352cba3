# Convergence over sensor elevation lambda x target elevation alpha (paper's spacecraft and gains):
# points beyond the Eq. 11 boundary |alpha| <= 90 deg - |lambda| are infeasible (kept, no runs).
#   python -m baselines.sweep baselines/sweeps/lambda_alpha.yml --out results/sweeps/lambda_alpha
name: lambda_alpha
design: grid
runs: 40
seed: 0
common_starts: true      # the same uniform draws at every point (scaled by its H0): smoother maps
t_max: 1500
chunk_runs: 50
parameters:
  sensor_elevation_deg: {range: [0, 80, 10]}
  target_elevation_deg: {range: [0, 85, 5]}
plots: [[sensor_elevation_deg, target_elevation_deg]]
