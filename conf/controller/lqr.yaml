# Discrete LQR on the zero-order-hold discretisation of the nominal linearisation at dt:
# minimises Σ xᵀQx + R F² with u = -K x. null means the reward's own weights: Q = diag(w), R = 0.1.
defaults:
  - lqr_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: lqr
Q: null
R: null
discrete: true
design: nominal
