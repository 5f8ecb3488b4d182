# The shipped DDPG policy (fipwc_cli/policies/ddpg/), trained with `fipwc train agent=ddpg`.
defaults:
  - policy_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: policy
label: ddpg
path: shipped:ddpg
device: cpu
