seed: 3
threads: null
out_dir: outputs/estight
plant:
  m_t: 0.019
  m_b: 0.0215
  m_c: 0.18
  L: 0.32
  k1: 2.0
  k2: 8.0
  b1: 0.001
  b2: 0.001
  b3: 12.0
  g: 9.81
  tip_phi_gravity: false
disturbance:
  name: paper
  sigma_is: diffusion
  discretization: exact
  zdot:
    enabled: true
    kappa: 0.01
    mu: 0.0
    sigma: 0.1
    y0: 0.0
    units: m/s
  phidot:
    enabled: true
    kappa: 10.0
    mu: 0.0
    sigma: 1.0
    y0: 0.0
    units: deg/s
  thetadot:
    enabled: true
    kappa: 10.0
    mu: 0.0
    sigma: 1.0
    y0: 0.0
    units: deg/s
uncertainty:
  name: paper
  enabled: true
  spread: std
  scale: 0.5
sim:
  dt: 0.01
  duration: 10.0
  F_max: 20.0
  reward:
    weights:
    - 0.1
    - 0.5
    - 1.0
    - 1.0
    - 1.2
    - 1.0
    force_weight: 0.1
    bound: 1000000000.0
    diverged_reward: -10000000.0
controller:
  name: pd
  label: null
  gains:
    kp_phi: -1.013
    kd_phi: -0.05049
    kp_theta: -0.4204
    kd_theta: 0.1046
    kp_z: 0.06849
    kd_z: -0.6124
mc:
  runs: 10000
  chunk_size: 1000
  workers: 1
  resume: false
  rerun: false
  studies_dir: outputs/estight/studies
  record: false
  bootstrap: 2000
  progress: true
  reuse_any_label: true
  shards: 1
  shard: null
  backend: local
  ray_address: null
simulate:
  run: 0
  gif: false
  gif_stride: 5
agent:
  name: es_tight
  algo: es
  total_timesteps: 30
  actor_layers:
  - 16
  critic_layers:
  - 64
  - 64
  activation: tanh
  learning_rate: 0.001
  actor_lr_scale: 1.0
  actor_warmup: 0
  gamma: 0.99
  batch_size: 256
  buffer_size: 200000
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  tau: 0.005
  final_layer_init: 0.003
  noise:
    kind: none
    sigma: 0.3
    sigma_min: 0.0
    anneal_fraction: 1.0
    theta: 0.15
    dt: 0.01
  aids:
    obs_scale: null
    obs_clip: 10.0
    reward_scale: 1.0
    reward_clip: null
    reward_log: null
    terminate_angle_deg: null
    terminate_penalty: 0.0
    action_repeat: 1
    action_penalty: 0.0
  features:
  - state
  - angles
  - delta
  - last_action
  - time
  scenarios:
  - no_zdot
  residual:
    base: adaptive_tight
    scale: 5.0
  es:
    method: openai
    generations: 30
    pairs: 16
    runs: 50
    sigma: 0.015
    lr: 0.005
    weight_decay: 0.005
    eval_every: 5
    fitness: relative
  extra: {}
train:
  out_dir: outputs/estight/models
  device: cpu
  n_envs: 64
  eval_freq: 100000
  eval_runs: 200
  eval_seed: 10000
  checkpoint_freq: 1000000
  keep_checkpoints: 2
  resume: false
  overwrite: false
  progress: false
  tensorboard: true
  torch_threads: 1
compare:
  controllers:
  - pd
  - ddpg
  - best
  - memory
  - nonlinear
  - adaptive
  - zero
  - lqr
  scenarios:
  - no_zdot
  - paper
  seeds: {}
  from_dir: null
  allow_mixed: false
  figures: true
tune: null
