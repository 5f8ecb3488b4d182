# ES over a ±5 N residual on the drift law (conf/controller/drift_law.yaml), with d_ż: the learned row that starts
# from the best causal row in the paper's scenario. The drift law's observer is its memory, reset per run; the
# residual map tells it the force really applied (its `applied` hook). Trained on the paper's d_ż scenario only:
# without d_ż the drift law is the nonlinear law (its dead zone keeps it out of drift mode), where agent=es already
# trains a residual. Checkpoints are chosen on the validation seed (10000), never on evaluation seed 0.
defaults:
  - es
  - _self_
name: es_drift
scenarios: [paper]
residual:
  base: drift_law
  scale: 5.0                  # ±5 N: a correction of the law's swing, not a new law
es:
  generations: 40
  runs: 100                   # episodes per candidate, new ones every generation
  eval_every: 5
total_timesteps: 40
