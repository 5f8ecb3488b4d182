# A trained stable-baselines3 actor (DDPG/TD3/SAC .zip). Set the path: controller.path=PATH
name: policy
path: null
device: cpu
