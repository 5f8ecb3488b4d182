# The nonlinear law with an online drift observer, redesigned for the d_ż drift (fipwc_cli/controllers/drift_law.py):
#   F = Σ (p_j + w·(r_j + q_j·G_j(x))) f_j(x_e) + w·(a·ŷ + h·d·s̄ + c_β·β̂·ż_e)  [N], saturated at F_max;
#   ŷ [m/s] from a 2-state Kalman filter on the cart's momentum balance (it identifies b1+b2+b3 online), w ∈ [0, 1]
#   the latched drift weight (0 without d_ż: then the nonlinear law to the bit).
# Tuned by CMA-ES (docs/experiments/drift_law.py tune) on TUNING seed 1001 only: 13 coefficients on runs 0-249 of
# both scenarios, then all 23 of q, r, c_v, c_z, a on runs 0-299 with d_ż (logs drift_law_tune1.log, _tune2.log);
# h_φ, h_θ, c_β stay 0 (a grid on seed 1005 found them no help: drift_law_scan.log). Checked on seeds 1002 and 1003.
# Evaluation seed 0 was never used for tuning or selection (docs/experiments/drift_law.md).
defaults:
  - drift_law_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: drift_law
label: null              # name in results; null: drift_law
base_params: null        # the nonlinear law's 10 coefficients (names as conf/controller/nonlinear.yaml); null: the shipped ones
corrections:             # q_j, added to p_j in drift mode, gated by d_φ = (1 - cos φ)/2, d_θ, or D (either link down); units of p_j
  sin_phi: -14.566
  phidot_cos_phi: -0.80395
  sin_theta: 2.1658
  thetadot_cos_theta: -2.2618
  phidot: 0.27853
  thetadot: -6.512e-05
  z: -74.636
  zdot: 2.2379
  sin_phi_up: -71.244
  sin_theta_up: 2.1628
drift_corrections:       # r_j, added to p_j in drift mode at any posture; units of p_j
  sin_phi: 19.397
  phidot_cos_phi: 0.28006
  sin_theta: -8.3575
  thetadot_cos_theta: 0.22387
  phidot: 0.25088
  thetadot: -0.045932
  z: -78.171
  zdot: 2.9071
  sin_phi_up: -5.1954
  sin_theta_up: 1.0276
coast_velocity: -2.5789  # c_v (dimensionless): the ż term acts on ż - w·c_v·ŷ (the cart coasts with the drift)
coast_position: 1.4538   # c_z (dimensionless): the z term acts on z - z_r, z_r advanced by dt·w·c_z·ŷ
drift_feedforward: 26.19  # a [N·s/m]: w·a·ŷ added to the force
rest_phi: 0.0            # h_φ [N]: w·d_φ·h_φ·s̄_φ added, s̄_φ a moving average of sin φ (the hanging link's rest)
rest_theta: 0.0          # h_θ [N]: likewise for θ
friction_comp: 0.0       # c_β (dimensionless): w·c_β·β̂·ż_e added (compensates that share of the identified damping)
rest_rate: 1.0           # λ [1/s]: rate of the moving averages s̄_φ, s̄_θ
drift_sigmas: 3.0        # n_σ: the drift evidence is |ŷ| - n_σ·σ_y (σ_y the filter's std of ŷ)
drift_dead: 0.002        # m/s: evidence below this never starts drift mode (without d_ż it stays below 0)
drift_full: 0.01         # m/s: w = 1 once the largest evidence so far has reached this
meas_std: 1.0e-4         # kg·m/s: the momentum residual's std in the filter (the identity holds to ~1e-6 on RK4)
