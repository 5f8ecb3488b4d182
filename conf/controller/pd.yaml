# PD law F = kp_phi φ + kd_phi φ̇ + kp_theta θ + kd_theta θ̇ + kp_z z + kd_z ż  (N; angles in rad, z in m).
# Positive gains push the cart towards the lean. The paper gives no gains. These were found by
# Nelder-Mead (now `fipwc tune pd tune.sampler=nelder_mead`; from 4 starts, mean reward over both of the
# paper's scenarios on 200 runs of tuning seed 1000, F_max = 20 N); see docs/controllers/linear.md.
# The search settled on small gains of the "wrong" sign for φ: the springs already hold the pendulum up
# for ~89% of the draws, and pushing against the lean damps the cart-driven swing better than pushing with it.
defaults:
  - pd_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: pd
gains:
  kp_phi: -1.013
  kd_phi: -0.05049
  kp_theta: -0.4204
  kd_theta: 0.1046
  kp_z: 0.06849
  kd_z: -0.6124
