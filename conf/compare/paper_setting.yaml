# @package _global_
# `fipwc compare compare=paper_setting`: Table 1 in the reading of the paper that fits its PD rows best
# (docs/pd_paper_fit.md): σ of the OU processes is the diffusion coefficient (keras-rl's convention), the
# "covariance of 50%" is a variance (variance = 0.5·nominal), and there is no force limit (the paper's
# action space is ℝ). This file sets those three values globally, so they apply to every study of the
# comparison (and only command-line overrides beat them). Rows: PD fitted to the paper's PD rows, the
# textbook pole-placement PD, zero force, LQR and the shipped learned policies (ddpg, best). The learned
# policies apply their own action maps (a residual's base law included) with no clipping.
compare:
  controllers: [pd_paper_fit, pd_textbook, zero, lqr, ddpg, best]
  scenarios: [no_zdot, paper]
  from_dir: null
  allow_mixed: false
  figures: true
disturbance:
  sigma_is: diffusion
uncertainty:
  spread: variance
sim:
  F_max: null
