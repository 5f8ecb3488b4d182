# ES over a ±5 N residual on controller=adaptive_tight (conf/controller/adaptive_tight.yaml), without d_ż: the learned
# row with memory that starts from the best causal row of that scenario (the law's filter is the memory, reset per
# run; the residual map tells it the force really applied). Everything else as agent=es_memory; without d_ż only,
# since with d_ż adaptive_tight hands over to the nonlinear law within a few steps. Checkpoints are chosen on the
# validation seed (10000), never on evaluation seed 0.
defaults:
  - es_memory
  - _self_
name: es_tight
scenarios: [no_zdot]
residual:
  base: adaptive_tight
