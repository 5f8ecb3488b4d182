# The paper's DDPG setup (keras-rl): actor 20 x 256, critic 20 x 512, lr 1e-3, gamma 0.99,
# batch 512, 100,000 steps, OU exploration noise with a linearly annealed scale.
# Slow on a CPU (hours); meant for a GPU: train.device=cuda.
name: ddpg_paper
algo: ddpg
total_timesteps: 100000
actor_layers: [256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256, 256]
critic_layers: [512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512, 512]
activation: relu              # (paper: silent; keras-rl examples use relu)
learning_rate: 1.0e-3
gamma: 0.99
batch_size: 512
buffer_size: 100000           # keras-rl SequentialMemory limit (paper: silent)
learning_starts: 100          # keras-rl nb_steps_warmup (paper: silent)
train_freq: 1
gradient_steps: 1
tau: 0.001                    # keras-rl target_model_update=1e-3 (paper: silent)
final_layer_init: 3.0e-3      # keras-rl's DDPG examples and the DDPG paper init the output layer this way (paper: silent)
noise:
  kind: annealed_ou
  sigma: 0.3
  sigma_min: 0.0
  anneal_fraction: 1.0
  theta: 0.15
  dt: 0.01
aids:                         # the paper used none
  obs_scale: null
  obs_clip: 10.0
  reward_scale: 1.0
  reward_clip: null
  terminate_angle_deg: null
  terminate_penalty: 0.0
extra: {}
