# DDPG in about 10 minutes per seed on a 2-core CPU: `fipwc train agent=ddpg_fast seed=N`.
# agent=ddpg (the shipped recipe, 4 M transitions, 52 min) with four changes; docs/training.md ("DDPG in 10 minutes") has
# the diagnosis and the runs that led here. Five seeds took 556-575 s each (docs/seed_runs/).
defaults:
  - ddpg
  - _self_
name: ddpg_fast
total_timesteps: 1000000      # from 4,000,000: the shipped run beat PD's validation mean from 200k on
gradient_steps: 4             # 4 x 512 per 64 transitions: the same samples per transition as 8 x 256,
batch_size: 512               #   1.3x the transitions/s (benchmarks/train_throughput.py)
noise:
  kind: annealed_gaussian     # sigma 0.3 -> 0.03 (3 N -> 0.3 N per decision) over the run; alone it did not fix
  sigma: 0.3                  #   the quiet runs (docs/training.md), and its share in this recipe is not isolated
  sigma_min: 0.03
  anneal_fraction: 1.0
aids:
  reward_log: 0.03            # a decision's cost c is trained on as 0.03·log(1 + c/0.03): quiet runs (c ~ 0.005)
  reward_scale: 1.0           #   keep their cost, the drift's (~2.5) and falls' are compressed, so the critic can
                              #   resolve the force a residual wastes near upright (the median run without d_z)
