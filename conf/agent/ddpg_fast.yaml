# DDPG in about 15 minutes per seed on a 2-core CPU (issue 25): `fipwc train agent=ddpg_fast seed=N`.
# agent=ddpg (the shipped recipe, 52 min) with four changes, each measured (README "Training"):
defaults:
  - ddpg
  - _self_
name: ddpg_fast
total_timesteps: 1000000      # from 4,000,000: the shipped run beat PD's validation mean from 200k on
gradient_steps: 4             # 4 x 512 per 64 transitions: the same samples per transition as 8 x 256,
batch_size: 512               #   1.2-1.4x the transitions/s (benchmarks/train_throughput.py)
noise:
  kind: annealed_gaussian     # sigma 0.3 -> 0.03 (3 N -> 0.3 N per decision) over the run: with a fixed 3 N the
  sigma: 0.3                  #   quiet upright states never reach the buffer, and the actor kept 2.2 N rms of
  sigma_min: 0.03             #   residual force on a typical run without d_z (PD: 0.04 N); see README
  anneal_fraction: 1.0
