# A causal planner for the d_ż drift (fipwc_cli/controllers/ce_planner.py; its solver in ilqr.py): every `replan`
# steps, per run, shrinking-horizon iLQR on the engine's own step from the measured state to the episode's end, with
# the plant the adaptive law's filter identifies online and the ż disturbance held at the drift observer's estimate
# (certainty equivalence: its future increments replaced by their mean, 0). Between re-plans the plan's own
# time-varying feedback acts. The clairvoyant bound solves the same problem knowing the true plant and the whole
# disturbance path. Its four numbers were set once, before any evaluation, from a 3-run smoke test on tuning seed
# 1000 (docs/experiments/ce_planner.md); nothing was tuned on seed 0. Cost: seconds of CPU per run (docs).
defaults:
  - ce_ilqr_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: ce_ilqr
label: null              # name in results; null: ce_ilqr. With plant=true it must contain "oracle"
plant: adaptive          # adaptive: the adaptive law's online estimate of k1, k2, b1, b2, b3 | true: an oracle
replan: 10               # steps between re-plans (≥ 1; 10 = 0.1 s)
horizon: null            # steps planned ahead (≥ 1); null: to the episode's end (shrinking horizon)
iterations: 3            # iLQR iterations per re-plan from the previous plan (≥ 1)
fresh_iterations: 10     # from the nonlinear law's run on the model (step 0, or when it beats the previous plan)
estimate_sigmas: 4.0     # plant=adaptive: each estimate clipped at the prior's mean + 4 stds (null: not clipped)
error_memory: 0.95       # plant=adaptive: per-step decay of the two models' one-step prediction errors (the lower one plans)
model_error_max: 1.0     # plant=adaptive: (rad/s)²; once both models predict worse than this, the drift law takes the run
