"""Training of stable-baselines3 agents (DDPG, TD3, SAC) on ``fipwc/FIPWC-v0``."""
