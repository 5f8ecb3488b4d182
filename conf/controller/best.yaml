# The best shipped learned policy (fipwc_cli/policies/best/): see its README for how it was found.
defaults:
  - policy_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: policy
label: best
path: shipped:best
device: cpu
