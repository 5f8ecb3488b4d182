# @package _global_
# `fipwc tune nonlinear`: Optuna search for the ten coefficients of conf/controller/nonlinear.yaml
#   F = Σ pⱼ fⱼ(x) (fipwc_cli/controllers/nonlinear.py), scored like `fipwc tune pd` (see conf/tune/pd.yaml).
# CMA-ES (python -m fipwc_cli.tune.nonlinear_cma) found the shipped coefficients; this is the
# Optuna route, stored and resumable, starting from those coefficients.
defaults:
  - override /controller: nonlinear

tune:
  target: nonlinear
  name: nonlinear
  storage: null
  out_dir: ${oc.select:out_dir,outputs}/tune
  trials: 100
  runs: 200
  seed: 1000
  scenarios: [paper, no_zdot]
  objective: mean           # maximise the mean reward (the only objective for this target)
  sampler: tpe
  startup_trials: 10
  enqueue_current: true     # the first trial is the shipped coefficients
  pruner: none
  n_jobs: 1
  worker: 0
  preset: ${tune.name}_tuned
  preset_dir: ${oc.select:out_dir,outputs}/conf
  key_prefix: controller.params
  budget: []
  space:
    sin_phi: {low: 0.0, high: 300.0}              # N per unit sin φ
    phidot_cos_phi: {low: -20.0, high: 20.0}      # N·s/rad on φ̇ cos φ
    sin_theta: {low: -50.0, high: 150.0}          # N per unit sin θ
    thetadot_cos_theta: {low: -10.0, high: 10.0}  # N·s/rad on θ̇ cos θ
    phidot: {low: -5.0, high: 5.0}                # N·s/rad on φ̇
    thetadot: {low: -5.0, high: 5.0}              # N·s/rad on θ̇
    z: {low: -200.0, high: 50.0}                  # N/m on z
    zdot: {low: -100.0, high: 20.0}               # N·s/m on ż
    sin_phi_up: {low: -150.0, high: 50.0}         # N on sin φ (1 + cos φ)/2 (acts near upright only)
    sin_theta_up: {low: -50.0, high: 50.0}        # N on sin θ (1 + cos θ)/2
