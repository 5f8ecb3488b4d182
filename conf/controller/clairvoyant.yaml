# The clairvoyant bound (fipwc_cli/controllers/clairvoyant.py; its OCP in clairvoyant_ocp.py): per run, the
# whole-episode optimal forces for a controller that knows the run's TRUE plant (k1, k2, b1, b2, b3) and its ENTIRE
# OU disturbance path. An ORACLE (no deployable controller knows either), so its label must say so. Before each
# chunk it solves, per run, max Σ r_k over the episode's forces |F_k| ≤ sim.F_max (no bound with sim.F_max=null) with
# the engine's exact step (RK4, then the OU sample added to ż, φ̇, θ̇) as multiple-shooting constraints, by IPOPT,
# warm-started from a causal law's trajectory; then it replays the kept forces open loop, so the study's reward is
# the engine's own replay. Failed solves keep the warm start's forces and are counted (solver_failures).
# Cost: seconds per run of 1000 steps on one core (docs: the measured times); the plans are made when a chunk starts.
defaults:
  - clairvoyant_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: clairvoyant
label: Clairvoyant bound (oracle)  # name in results; must contain "oracle"
warm_start: [nonlinear]  # causal laws whose trajectories start the solves, each solved from, best replay kept: nonlinear | adaptive | adaptive_tight
max_iter: 1000           # IPOPT iterations per solve (≥ 1); a solve that reaches it counts as failed
tol: 1.0e-8              # IPOPT's convergence tolerance (> 0, dimensionless: its scaled optimality error)
linear_solver: mumps     # IPOPT's sparse linear solver (mumps ships with CasADi)
jit: true                # compile the per-step Jacobian and Hessian to C once per controller (needs a C compiler, a few s); false: CasADi's interpreter, ~5x slower
solver_options:          # further CasADi nlpsol / IPOPT options, passed as given (IPOPT's with the "ipopt." prefix)
  print_time: false                 # no CasADi timing report per solve
  ipopt.print_level: 0              # IPOPT silent
  ipopt.sb: "yes"                   # no IPOPT banner
  ipopt.mu_strategy: adaptive       # barrier parameter update (fewer iterations here than monotone)
  ipopt.bound_relax_factor: 0.0     # keep |F| ≤ F_max exact, so the replay (which saturates) applies the planned force
