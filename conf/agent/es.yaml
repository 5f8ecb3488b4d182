# Evolution strategy (fipwc_cli/train/es.py): direct policy search on the paper's episode reward with the
# batch MC engine. A small MLP residual on the tuned nonlinear law: F = nonlinear(x) + 20 N · a.
# `fipwc train agent=es` trains the shipped policy fipwc_cli/policies/best/.
name: es
algo: es
features: [state, angles, delta, last_action, time]
residual:
  base: nonlinear
  scale: 20.0                 # full authority: the base's gains are large, a small correction is overridden
actor_layers: [32]            # one hidden layer (609 weights with the 17 inputs)
activation: tanh
es:
  generations: 150
  pairs: 16                   # 32 candidates per generation
  runs: 100                   # episodes per candidate and scenario, new ones every generation
  sigma: 0.1
  lr: 0.02
  weight_decay: 0.005
  scenarios: [paper, no_zdot]
  eval_every: 5
# Unused by ES (kept so the shared schema validates):
total_timesteps: 150
noise:
  kind: none
aids:
  obs_scale: null
extra: {}
