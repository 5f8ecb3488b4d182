# controller=ce_ilqr planning on each run's TRUE drawn plant instead of the adaptive filter's estimate: an oracle (no
# deployable controller knows k1, k2, b1, b2, b3), so its label says so in every table. It measures what the
# identification costs the causal planner. Everything else as conf/controller/ce_ilqr.yaml.
defaults:
  - ce_ilqr
  - _self_
label: CE iLQR (true plant, oracle)
plant: "true"          # a string: the oracle input
