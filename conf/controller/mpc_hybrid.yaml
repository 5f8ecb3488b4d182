# The hybrid MPC (fipwc_cli/controllers/mpc.py, base: nonlinear): the nonlinear law
# (conf/controller/nonlinear.yaml) is applied at every step and keeps its posture feedback; the MPC plans a
# correction δ on top of it, F = law(x) + δ, with the law evaluated on every predicted step, to damp the swing and
# save force. δ = 0 (the law itself) is always feasible. Tuned on seed 1000 only (docs/experiments/mpc_floor.md).
defaults:
  - mpc_hybrid_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: mpc_hybrid
label: null
plant: nominal
model: nonlinear
horizon: 30
hold: 5
replan: 5
forecast: mean
terminal: none
angle_limit: null
angle_weight: 100.0
base: nonlinear
delta_max: 5.0
warm_start: true
solver: sqpmethod
solver_options: {max_iter: 10}
jit: false
max_solve_time: null
drift_handover: null
handover_params: null
adaptive: {}
