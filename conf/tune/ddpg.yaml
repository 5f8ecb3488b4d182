# @package _global_
# `fipwc tune ddpg`: Optuna search for the hyper-parameters of `agent=ddpg` (stable-baselines3 DDPG on
# the batched env). Each trial trains with `fipwc train`'s own loop in its own folder
# (<out_dir>/<name>/trials/<number>/), in segments of train.eval_freq transitions (resumed from the
# segment's checkpoint). After each segment the trial reports its validation mean (train.eval_runs runs
# of validation seed train.eval_seed, both scenarios) and the pruner may stop it. A finished trial scores
# its best_model.zip on `tune.runs` runs of tuning seed `tune.seed` in each of `tune.scenarios`.
defaults:
  - override /agent: ddpg

tune:
  target: ddpg
  name: ddpg
  storage: null
  out_dir: ${oc.select:out_dir,outputs}/tune
  trials: 20
  runs: 200
  seed: 1000
  scenarios: [paper, no_zdot]
  objective: mean
  sampler: tpe
  startup_trials: 5
  enqueue_current: true
  pruner: median
  pruner_startup_trials: 2
  pruner_warmup_steps: 0    # reports (in transitions) before a trial can be pruned
  pruner_threshold: null
  n_jobs: 1
  worker: 0
  preset: ${tune.name}_tuned   # written as <preset_dir>/agent/<preset>.yaml (and controller/<preset>.yaml: the best model)
  preset_dir: ${oc.select:out_dir,outputs}/conf
  key_prefix: agent
  budget: [agent.total_timesteps, agent.buffer_size]   # agent keys set below for tuning only
  space:
    learning_rate: {low: 3.0e-5, high: 1.0e-3, log: true}   # the critic's learning rate
    actor_lr_scale: {low: 0.1, high: 1.0, log: true}        # the actor's rate relative to the critic's
    gamma: {low: 0.95, high: 0.995}                         # discount per decision (0.05 s)
    tau: {low: 0.001, high: 0.02, log: true}                # target-network soft update
    batch_size: {choices: [128, 256, 512]}                  # transitions per gradient step
    noise_sigma: {key: agent.noise.sigma, low: 0.05, high: 0.6}      # exploration std, in units of the residual scale
    action_penalty: {key: agent.aids.action_penalty, low: 0.0, high: 0.2}   # training reward - this · a² per decision

# The tuning budget per trial (plain config keys, so `agent.total_timesteps=...` on the command line changes it).
# The written agent preset keeps agent=ddpg's own values of the `tune.budget` keys.
agent:
  total_timesteps: 400000
  buffer_size: 400000
train:
  eval_freq: 100000
  eval_runs: 100
  tensorboard: false
