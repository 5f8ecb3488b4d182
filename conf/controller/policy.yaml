# A trained stable-baselines3 actor (DDPG/TD3/SAC .zip): controller=policy controller.path=PATH.
# label names it in results; null uses the model's run folder (e.g. ddpg-seed0).
defaults:
  - policy_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: policy
label: null
path: null
device: cpu
