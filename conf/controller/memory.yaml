# The shipped learned policy with memory (fipwc_cli/policies/memory/): ES over a ±5 N residual on the adaptive law,
# whose online identifier is its memory (reset per run). See its README for how it was found and what it adds.
defaults:
  - policy_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: policy
label: memory
path: shipped:memory
device: cpu
