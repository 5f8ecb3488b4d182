# Default DDPG preset (the paper's algorithm), set up to learn on a 2-core CPU in under an hour:
# `fipwc train agent=ddpg`. It trained the shipped policy fipwc_cli/policies/ddpg/.
# The paper's own network and learning setup is agent=ddpg_paper. Choices the paper is silent on are
# marked (paper: silent); each departure from the earlier preset is explained in docs/training.md.
name: ddpg
algo: ddpg
total_timesteps: 4000000      # transitions (decisions summed over all envs) = 20,000 episodes (paper: 100,000 steps)
features: [state, angles, delta, last_action, time]   # fipwc_cli/policy_inputs.py: wide fixed scales, never clipped
scenarios: [paper, no_zdot]   # half the envs train without the ż drift; checkpoints are chosen on both
residual:
  base: pd                    # F = PD(x) + 10 N · a: the agent learns a bounded correction to the tuned PD
  scale: 10.0                 # N per unit action
actor_layers: [64, 64]        # paper: 20 x 256
critic_layers: [256, 256]     # paper: 20 x 512
activation: relu              # (paper: silent)
learning_rate: 3.0e-4         # the critic's (paper: 1e-3 for both)
actor_lr_scale: 0.33          # the actor learns at 1e-4: slower than its critic
actor_warmup: 100000          # transitions during which only the critic learns (the value of PD first)
gamma: 0.98                   # per decision of 0.05 s: a 2.5 s horizon (paper: 0.99 per 0.01 s step)
batch_size: 256               # paper: 512
buffer_size: 1000000          # (paper: silent)
learning_starts: 20000        # (paper: silent) transitions before the first update
train_freq: 1                 # one vector step (n_envs transitions) between update rounds
gradient_steps: 8             # updates per vector step: 8 per 64 transitions
tau: 0.005                    # target-network soft update (paper: silent)
final_layer_init: 3.0e-3      # actor output layer ~ U(±3e-3) (DDPG paper): the first policy is PD itself
noise:
  kind: gaussian              # independent per decision: exploration, not a slow bias (see docs/training.md)
  sigma: 0.3                  # 0.3 x 10 N = 3 N per decision: the critic must see the action range
  sigma_min: 0.0              # (unused by gaussian noise)
  anneal_fraction: 1.0
  theta: 0.15
  dt: 0.01
aids:                         # training only; evaluation always uses the paper's reward, every 0.01 s
  obs_scale: null             # features are scaled by fixed wide scales instead (no saturating clip)
  obs_clip: 10.0
  reward_scale: 0.1           # a scale instead of a floor: fallen and fallen-and-spinning stay apart
  reward_clip: null
  terminate_angle_deg: null
  terminate_penalty: 0.0
  action_repeat: 5            # one decision per 0.05 s in training
  action_penalty: 0.05        # training reward - 0.05 a² per decision: the actor stays where its critic has data
extra: {}
