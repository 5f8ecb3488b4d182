# Evolution strategy (fipwc_cli/train/es.py): direct policy search on the paper's episode reward with the
# batch MC engine: CMA-ES on a linear (tanh-bounded) residual on the tuned nonlinear law, F = nonlinear(x) + 20 N · a.
# `fipwc train agent=es` trains the shipped policy fipwc_cli/policies/best/.
name: es
algo: es
features: [state, angles, delta, last_action, time]
residual:
  base: nonlinear
  scale: 20.0                 # full authority: the base's gains are large, a small correction is overridden
scenarios: [paper, no_zdot]   # fitness: the mean over both of the paper's scenarios
actor_layers: []              # a linear residual on the 18 inputs (19 weights), tanh-bounded
activation: tanh
es:
  method: cma                 # CMA-ES: adapts a step size per direction (openai: antithetic ES + Adam)
  generations: 150
  pairs: 16                   # 32 candidates per generation
  runs: 100                   # episodes per candidate and scenario, new ones every generation
  sigma: 0.03
  lr: 0.02
  weight_decay: 0.005
  eval_every: 5
# Unused by ES (kept so the shared schema validates):
total_timesteps: 150
noise:
  kind: none
aids:
  obs_scale: null
extra: {}
