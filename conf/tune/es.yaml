# @package _global_
# `fipwc tune es`: Optuna search for the hyper-parameters of `agent=es` (fipwc_cli/train/es.py).
# Each trial trains an ES run with `fipwc train`'s own loop in its own folder
# (<out_dir>/<name>/trials/<number>/), in segments of agent.es.eval_every generations. After each
# segment the trial reports its validation mean (train.eval_runs runs of validation seed
# train.eval_seed, both scenarios) and the pruner may stop it. A finished trial scores its
# best_model.zip on `tune.runs` runs of tuning seed `tune.seed` in each of `tune.scenarios`.
defaults:
  - override /agent: es

tune:
  target: es
  name: es
  storage: null
  out_dir: ${oc.select:out_dir,outputs}/tune
  trials: 20
  runs: 200
  seed: 1000
  scenarios: [paper, no_zdot]
  objective: mean
  sampler: tpe
  startup_trials: 5
  enqueue_current: true     # the first trial is the configured agent=es preset
  pruner: median            # median (Optuna MedianPruner) | halving (SuccessiveHalving) | threshold | none
  pruner_startup_trials: 2  # median: trials that finish unpruned before pruning starts
  pruner_warmup_steps: 0    # median: reports (in generations) before a trial can be pruned
  pruner_threshold: null    # threshold: prune a trial whose validation mean falls below this
  n_jobs: 1
  worker: 0
  preset: ${tune.name}_tuned   # written as <preset_dir>/agent/<preset>.yaml (and controller/<preset>.yaml: the best model)
  preset_dir: ${oc.select:out_dir,outputs}/conf
  key_prefix: agent.es
  budget: [agent.es.generations, agent.es.eval_every]   # agent keys set below for tuning only
  space:
    sigma: {low: 0.003, high: 0.1, log: true}     # perturbation std in weight space
    lr: {low: 0.0005, high: 0.05, log: true}      # Adam step size
    weight_decay: {low: 0.0, high: 0.02}          # L2 pull on the weights, per update (× lr)
    pairs: {type: int, low: 4, high: 32}          # antithetic pairs per generation (2·pairs candidates)
    scale: {key: agent.residual.scale, low: 2.0, high: 40.0}   # N per unit action of the residual

# The tuning budget per trial (plain config keys, so `agent.es.generations=10` on the command line changes it).
# The written agent preset keeps agent=es's own values of the `tune.budget` keys.
agent:
  es:
    generations: 30
    eval_every: 5
train:
  eval_runs: 100
