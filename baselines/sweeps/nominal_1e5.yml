# One point (the paper's nominal case), 100,000 runs: the overhead measurement of docs/scale-out.md
#   python -m baselines.sweep.bench baselines/sweeps/nominal_1e5.yml --workers 2
name: nominal_1e5
runs: 100000
seed: 0
chunk_runs: 1000
parameters:
  residual_momentum: [0.85]
