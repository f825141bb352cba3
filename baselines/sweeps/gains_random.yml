# A random design over the controller's gains (Eq. 29's kappa, the nutation bound eps_max, the precession
# bound k) at the nominal case; heat maps become scatter plots.
#   python -m baselines.sweep baselines/sweeps/gains_random.yml --out results/sweeps/gains_random
name: gains_random
design: random
points: 40
runs: 100
seed: 0
parameters:
  kappa: {uniform: [0.02, 0.9]}
  eps_max_deg: {uniform: [5, 45]}
  k_psi: {uniform: [0.3, 0.95]}
plots: [[kappa, eps_max_deg]]
