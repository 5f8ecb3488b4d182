# SAC (entropy-regularised, stochastic actor; evaluated with its deterministic mean action).
defaults:
  - ddpg
name: sac
algo: sac
learning_rate: 3.0e-4
noise:
  kind: none                  # SAC explores through its entropy bonus
extra:
  ent_coef: auto
