# A textbook PD for the inverted pendulum, pushing towards the lean:
#   F = kp_phi φ + kd_phi φ̇ + kp_theta θ + kd_theta θ̇ + kp_z z + kd_z ż  (N; angles in rad, z in m).
# Method: pole placement on the nominal linearisation (fipwc_cli/controllers/textbook.py; reproduce with
# `python -m fipwc_cli.controllers.textbook`). Open-loop poles -66.14, -0.2185±19.86j, -0.0933±7.697j, 0.
# Textbook rule: keep each pendulum mode's natural frequency and raise its damping to ζ = 0.7, keep the
# cart-friction pole, move the cart-position pole from 0 to -1 rad/s. Closed-loop poles (nominal plant):
# -66.14, -13.90±14.18j, -5.388±5.497j, -1. python-control `place`, full state feedback u = -K x, gains = -K.
# The design sees only the nominal plant: not the parameter spread, the disturbances, F_max or the paper.
defaults:
  - pd_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: pd
label: pd_textbook
gains:
  kp_phi: 81.92       # N/rad (positive: towards the lean)
  kd_phi: 0.63534     # N·s/rad
  kp_theta: 1.4749    # N/rad
  kd_theta: 3.3182    # N·s/rad
  kp_z: -12.002       # N/m
  kd_z: -3.0417       # N·s/m
