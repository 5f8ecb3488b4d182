# Default DDPG preset: small networks so it trains on a 2-core CPU in well under 30 minutes
# (`fipwc train agent=ddpg`, about 10 minutes). It trained the shipped policy fipwc_cli/policies/ddpg/.
# The paper's own setup is agent=ddpg_paper. Choices the paper is silent on are marked (paper: silent).
name: ddpg
algo: ddpg
total_timesteps: 40000        # agent decisions; x action_repeat 5 = 200,000 sim steps, 200 episodes (paper: 100,000 steps)
actor_layers: [64, 64]        # paper: 20 x 256; smaller trains far faster and is enough for 6 inputs
critic_layers: [64, 64]       # paper: 20 x 512
activation: relu              # (paper: silent)
learning_rate: 1.0e-4         # paper: alpha = 0.001; 1e-3 drove the actor to saturated forces within 5k steps
gamma: 0.98                   # per decision of 0.05 s, a 2.5 s horizon (paper: 0.99 per 0.01 s step, 1 s)
batch_size: 256               # paper: 512
buffer_size: 200000           # (paper: silent)
learning_starts: 2000         # (paper: silent) random-action warm-up decisions
train_freq: 1
gradient_steps: 1
tau: 0.005                    # target-network soft update (paper: silent)
final_layer_init: 3.0e-3      # actor output layer ~ U(±3e-3) as in the DDPG paper: the first policy is ~F = 0
noise:
  kind: annealed_ou           # keras-rl's OU process with linearly annealed scale
  sigma: 0.1                  # (paper: silent) keras-rl examples use 0.3; OU at dt 0.01 wanders far, 0.1 x 20 N is strong
  sigma_min: 0.02
  anneal_fraction: 0.8
  theta: 0.15
  dt: 0.01
aids:                         # training only; evaluation always uses the paper's reward
  obs_scale: [1.0, 1.0, 0.2, 2.0, 0.2, 2.0]   # typical magnitudes of z, ż, φ, φ̇, θ, θ̇
  obs_clip: 10.0
  reward_scale: 1.0
  reward_clip: 10.0           # no single step below -10 in training (a divergence is -1e7)
  terminate_angle_deg: null   # early termination taught the agent to fall fast (a small penalty
  terminate_penalty: 0.0      # is cheaper than the cost of staying fallen), so it is off
  action_repeat: 5            # one decision per 0.05 s in training; at 0.01 s one action barely moves the state
                              # and the critic cannot tell actions apart. Evaluation acts every 0.01 s.
extra: {}
