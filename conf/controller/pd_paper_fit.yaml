# PD gains FITTED TO THE PAPER's two PD rows of Table 1 (the one deliberate fit to the paper's numbers):
#   F = kp_phi φ + kd_phi φ̇ + kp_theta θ + kd_theta θ̇ + kp_z z + kd_z ż  (N; angles in rad, z in m).
# Fit (python -m fipwc_cli.tune.pd_paper_fit --target paper; docs/pd_paper_fit.md, log docs/pd_paper_fit.log):
# least squares on ln|mean| and ln std of both scenarios against -111.72 ± 183.52 (no d_ż) and
# -79,005.72 ± 132,957.99 (d_ż), Nelder-Mead from 5 starts on tuning seed 1000, checked on 10,000 runs of
# seed 0. Stage 1 swept 8 readings (150 tuning runs); the best reading, refitted on 1000 tuning runs
# (stage 2: --runs 1000 --maxfev 60 --sigma-is diffusion --spread variance), gave these gains.
# They are meant for THAT READING ONLY (compare=paper_setting sets it):
#   disturbance.sigma_is=diffusion uncertainty.spread=variance sim.F_max=null
# Seed 0 there (10,000 runs): -119.45 ± 6,395.87 without d_ż, -75,525.67 ± 112,183.38 with it. Three numbers
# are within a factor of 1.19 of the paper's; the std without d_ż is 35× too large: NOT within 2× on all four.
defaults:
  - pd_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: pd
label: pd_paper_fit
gains:
  kp_phi: 27.792      # N/rad (towards the lean)
  kd_phi: 0.73598     # N·s/rad
  kp_theta: 6.7444    # N/rad
  kd_theta: -0.32601  # N·s/rad
  kp_z: -9.6021       # N/m
  kd_z: -1.1417       # N·s/m
