# Adaptive control (fipwc_cli/controllers/adaptive.py; equations in its docstring and in ekf.py, riccati.py): per run, an
# iterated EKF identifies k1, k2, b1, b2, b3 and the three OU samples from one-step residuals of the
# simulator's own RK4 step; a certainty-equivalence discrete LQR is redesigned on the estimate at the
# scheduled steps; the nonlinear law (conf/controller/nonlinear.yaml) takes over at large angles and,
# for the rest of the run, once the cart drift is large. Constants tuned on seed 1000 only
# (docs/experiments/adaptive.log); evaluation seed 0 was never used for tuning.
defaults:
  - adaptive_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: adaptive
label: null                # name in results; null: adaptive
Q: null                    # LQR state weights, 6 numbers on [z, ż, φ, φ̇, θ, θ̇] (1/m², s²/m², 1/rad², ...); null: reward weights
R: null                    # LQR force weight [1/N²]; null: the reward's force weight (0.1)
schedule: [5, 10, 20, 40, 80, 160, 320, 640]  # steps (of dt = 0.01 s) at which each run's gain is redesigned
before_design: nonlinear   # force before the first redesign: nonlinear (the shipped law) or nominal_lqr (LQR on the prior mean)
handover_angle: 0.5        # rad: where |φ| or |θ| exceeds it, the step's force is the nonlinear law's
drift_handover: 0.02       # m/s: once the estimated ż disturbance |ŷ_ż| exceeds it, the nonlinear law for the rest of the run; null: never
feedforward: true          # design on [x, last OU sample] (feed-forward of the inferred disturbances); false: on x only
prior_spread: null         # prior std as a fraction of each nominal; null: the scenario's uncertainty (0.5 · nominal)
min_estimate: 0.001        # estimates are kept ≥ this fraction of their nominal (a folded normal is ≥ 0)
param_walk: 0.0            # random-walk std of the parameters per step, in prior stds (0: constant parameters)
meas_std: [1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9, 1.0e-9]  # filter's residual noise on [z, ż, φ, φ̇, θ, θ̇] (m, m/s, rad, rad/s, rad, rad/s)
fd_step: 1.0e-4            # finite-difference step of the parameter Jacobian, in prior stds
iterations: 2              # Gauss-Newton iterations of the iterated EKF update per step (1: plain EKF)
riccati_tol: 1.0e-12       # relative convergence tolerance of the doubling Riccati solver
riccati_max_iter: 80       # its iteration limit (a failed design keeps the previous gain)
handover_params: null      # the handover law's 10 coefficients (names as conf/controller/nonlinear.yaml); null: the shipped ones
