# TD3 (twin critics, delayed actor updates, target smoothing) with the ddpg preset's sizes and aids.
defaults:
  - ddpg
name: td3
algo: td3
noise:
  kind: gaussian
  sigma: 0.1
extra:
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
