# F = 0: the open-loop plant, a reference row.
defaults:
  - zero_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: zero
