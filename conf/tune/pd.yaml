# @package _global_
# `fipwc tune pd`: Optuna search for the six PD gains of conf/controller/pd.yaml (fipwc_cli/tune/).
# Each trial builds `controller=pd` with the trial's gains and scores it on `tune.runs` runs of tuning
# seed `tune.seed` in each of `tune.scenarios`, under the scenario composed from the command's Hydra
# overrides (e.g. `fipwc tune pd sim=unbounded disturbance.sigma_is=stationary_std`).
defaults:
  - override /controller: pd

tune:
  target: pd                # what is tuned: pd | nonlinear (controller gains) | es | ddpg (training hyper-parameters)
  name: pd                  # study name in the storage; results go to <out_dir>/<name>/
  storage: null             # any Optuna RDB URL; null: sqlite:///<out_dir>/<name>.db
  out_dir: ${oc.select:out_dir,outputs}/tune   # plots, best trial, trial run folders (under --out DIR)
  trials: 50                # trials run by this invocation (a rerun adds as many to the same study)
  runs: 200                 # MC runs per scenario in each evaluation
  seed: 1000                # tuning study seed: disjoint from evaluation seed 0 and validation seed 10000
  scenarios: [paper, no_zdot]   # objective: the mean over these variants (Table 1 scores both)
  objective: mean           # mean: maximise the mean reward; paper: minimise the log-ratio fit to the paper's PD rows
  sampler: tpe              # tpe | random | nelder_mead (scipy, from the best trial so far or the configured gains)
  startup_trials: 10        # tpe: random trials before the model-based ones
  enqueue_current: true     # a new study's first trial is the configured gains (the baseline to beat)
  pruner: none              # controller targets have no intermediate values to prune on
  n_jobs: 1                 # worker processes sharing the study (trials are split between them)
  worker: 0                 # worker index, for `-m tune.worker=0,1 hydra/launcher=joblib` (seeds its sampler)
  preset: ${tune.name}_retuned   # the best gains go to <preset_dir>/controller/<preset>.yaml (pd_tuned ships with fipwc)
  preset_dir: ${oc.select:out_dir,outputs}/conf   # searched by every command with the same --out (never the package's conf/)
  key_prefix: controller.gains   # a parameter without `key` sets <key_prefix>.<name>
  budget: []                # agent keys that only set the tuning budget (training targets)
  space:                    # parameter: range; float unless `type: int` or `choices`; `log: true` samples log-uniformly
    kp_phi: {low: -10.0, high: 10.0}    # N/rad on φ (positive pushes the cart towards the lean)
    kd_phi: {low: -2.0, high: 2.0}      # N·s/rad on φ̇
    kp_theta: {low: -10.0, high: 10.0}  # N/rad on θ
    kd_theta: {low: -2.0, high: 2.0}    # N·s/rad on θ̇
    kp_z: {low: -5.0, high: 5.0}        # N/m on the cart position z
    kd_z: {low: -5.0, high: 5.0}        # N·s/m on the cart speed ż
