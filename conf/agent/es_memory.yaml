# A learned policy with memory: ES over a residual on the adaptive law. The memory is the base law's
# online identifier (an iterated EKF over k1, k2, b1, b2, b3 and the OU samples, reset per run); the learned
# part is a 16-unit tanh network on the same inputs as agent=es, with ±5 N authority. The model file records
# the adaptive law's whole config (its action map), so evaluate, mc and compare apply exactly what training did.
# Train: fipwc train agent=es_memory   (about 0.2 M run-steps/s with the filter: ~20 s per generation here)
defaults:
  - es
  - _self_
name: es_memory
residual:
  base: adaptive
  scale: 5.0                  # ±5 N: the base law is precise (about -1 without d_ż), a correction must be small
es:
  generations: 30
  runs: 50                    # episodes per candidate and scenario (the filter makes each one ~10x dearer)
  eval_every: 5
  fitness: relative           # each scenario's paired gain over the adaptive law, scaled by its cost there: the
                              # pooled mean let the d_ż runs decide and the residual wrecked the no-d_ż balance
total_timesteps: 30
