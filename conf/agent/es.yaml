# Evolution strategy (fipwc_cli/train/es.py): direct policy search on the paper's episode reward with the
# batch MC engine. An MLP residual on the tuned nonlinear law, F = nonlinear(x) + 20 N · a, searched by
# OpenAI-style ES. `fipwc train agent=es` trains the shipped policy fipwc_cli/policies/best/ (bit for bit;
# 291 s on one core); docs/training.md ("Evolution strategies") lists the other searches that were tried.
name: es
algo: es
features: [state, angles, delta, last_action, time]
scenarios: [paper, no_zdot]   # fitness: the mean over both of the paper's scenarios
residual:
  base: nonlinear
  scale: 20.0                 # full authority: the base's gains are large, a small correction is absorbed
actor_layers: [16]            # one hidden layer: 18·16 + 16 + 16 + 1 = 321 weights
activation: tanh
es:
  method: openai              # openai: antithetic ES + Adam; cma: CMA-ES (for small, e.g. linear, policies)
  generations: 80             # the validation mean peaked at generation 80 of a 200-generation run and
                              # stayed flat to generation 145, where that run was stopped
  pairs: 16                   # 32 candidates per generation
  runs: 100                   # episodes per candidate and scenario, new ones every generation
  sigma: 0.015                # perturbation std; at 0.05–0.1 most perturbations of this sharp optimum hurt
  lr: 0.005
  weight_decay: 0.005
  eval_every: 5
# Unused by ES (kept so the shared schema validates):
total_timesteps: 80
noise:
  kind: none
aids:
  obs_scale: null
extra: {}
