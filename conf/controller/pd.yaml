# PD law F = kp_phi φ + kd_phi φ̇ + kp_theta θ + kd_theta θ̇ + kp_z z + kd_z ż  (N; angles in rad).
# Positive gains push the cart towards the lean. The paper gives no gains; these defaults come from
# `python -m fipwc_cli.controllers.tune_pd` (see README, "How the PD gains were found").
name: pd
gains:
  kp_phi: 5.0
  kd_phi: 0.5
  kp_theta: 5.0
  kd_theta: 0.5
  kp_z: 0.0
  kd_z: 0.0
