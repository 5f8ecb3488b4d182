# Nonlinear MPC on CasADi (fipwc_cli/controllers/mpc.py; the problem is in mpc_problem.py's docstring): the project's
# own RK4 step on CasADi symbols as the prediction model, the OU samples added after each predicted step as the
# engine does, multiple shooting, the paper's reward as the stage cost, |F| ≤ sim.F_max as a bound (none with
# sim.F_max=null). Failed or slow solves hand the steps up to the next re-plan to the nonlinear law
# (conf/controller/nonlinear.yaml) and are counted per run (solver_failures). Tuned on seed 1000 only
# (docs/experiments/mpc_floor.md); evaluation seed 0 was never used for tuning.
defaults:
  - mpc_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: mpc
label: null               # name in results; null: mpc
plant: nominal            # prediction model's k1, k2, b1, b2, b3: nominal | adaptive (the adaptive law's online estimate) | true (an oracle; see mpc_oracle.yaml)
model: nonlinear          # nonlinear: the RK4 step; linear: its Jacobian at x = 0 (the LQR check)
horizon: 30               # steps of dt = 0.01 s (0.3 s; the sweep in docs/experiments/mpc_floor.md)
hold: 5                   # steps each planned force is held (piecewise constant over 0.05 s); divides horizon
replan: 5                 # steps between solves (≤ horizon); the plan is applied open loop in between
forecast: mean            # OU samples ahead from the last inferred one: mean (a^j y), hold (y), none (0)
terminal: none            # none | lqr (the nominal Riccati cost-to-go) | rest (the end posture priced for the time left)
angle_limit: null         # rad: soft penalty on |φ|, |θ| beyond it in the prediction; null: none
angle_weight: 100.0       # its weight
base: none                # none: plan the force; nonlinear: plan a correction on top of the nonlinear law (mpc_hybrid)
delta_max: null           # N: bound on that correction (base: nonlinear only); null: none
warm_start: true          # start each solve from the last plan shifted; false: from a rollout of the nonlinear law
solver: sqpmethod         # CasADi nlpsol plugin: sqpmethod (SQP with qrqp), ipopt or fatrop (built in its stage order); with another than sqpmethod, drop max_iter: '~controller.solver_options.max_iter'
solver_options: {max_iter: 10}  # merged over the defaults of mpc.py SOLVER_DEFAULTS (e.g. {max_iter: 10}, or {ipopt.tol: 1e-8})
jit: false                # true: the NLP's functions compiled to C (gcc, cached in ~/.cache/fipwc/mpc_jit or $FIPWC_JIT_CACHE): the same results bit for bit, faster solves, a one-off compile per problem (docs/benchmarks.md)
max_solve_time: null      # s wall clock: slower solves are handed over (breaks bit-for-bit reproducibility); null: none
drift_handover: 0.05      # m/s: once the inferred |y_ż| exceeds it, the nonlinear law for the rest of the run; null: never
handover_params: null     # the handover law's 10 coefficients; null: conf/controller/nonlinear.yaml
adaptive: {}              # controller=adaptive options for its filter (plant: adaptive), e.g. {meas_std: [...]}
