defaults:
  - paper
tip_phi_gravity: true
