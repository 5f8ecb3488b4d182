"""Simulation engines: the batch Monte Carlo rollout and the single-episode trajectory."""
