# Nonlinear state feedback with bounded, periodic angle terms (fipwc_cli/controllers/nonlinear.py):
#   F = Σ params[j] · term_j(x)  [N], saturated at F_max; the terms are named below.
# The coefficients come from `python -m fipwc_cli.tune.nonlinear_cma --generations 150`: CMA-ES
# (popsize 16, from the tuned PD gains) on the mean reward over both of the paper's scenarios, 200 runs of
# tuning seed 1000 (disjoint from evaluation seed 0), F_max = 20 N; log in docs/nonlinear_tuning.log.
# It is the "best classical" row that the learned policies are measured against.
defaults:
  - nonlinear_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: nonlinear
params:
  sin_phi: 138.22              # N per unit sin φ (pushes towards the lean)
  phidot_cos_phi: -4.5654      # N·s/rad on φ̇ cos φ
  sin_theta: 49.96             # N per unit sin θ
  thetadot_cos_theta: -2.2842  # N·s/rad on θ̇ cos θ
  phidot: -0.82234             # N·s/rad
  thetadot: -0.11405           # N·s/rad
  z: -106.29                   # N/m
  zdot: -44.077                # N·s/m
  sin_phi_up: -55.3            # N on sin φ (1 + cos φ)/2: acts only near upright
  sin_theta_up: -5.5872        # N on sin θ (1 + cos θ)/2
