"""Exploration noise as SB3 ``ActionNoise``: keras-rl's annealed Ornstein-Uhlenbeck process, and Gaussian noise,
plain or annealed (``annealed_gaussian``: n_k = ε(k) ξ_k with the same linear ε(k)).

    n_{k+1} = n_k + θ (μ − n_k) dt + ε(k) √dt ξ_k,    ξ_k ~ N(0, 1)
    ε(k)    = max(ε_min, ε₀ − (ε₀ − ε_min) k / K)       (linear anneal over K calls)

The noise is in normalised action units (the action space is [−1, 1]). Its
random stream is its own ``numpy.random.Generator`` (seeded from the training
seed), so training is reproducible without relying on numpy's global state.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.noise import ActionNoise


class AnnealedOUActionNoise(ActionNoise):
    """OU action noise whose scale decays linearly from ``sigma`` to ``sigma_min`` over ``anneal_steps``."""

    def __init__(self, size: int, sigma: float, sigma_min: float, anneal_steps: int, theta: float = 0.15,
                 dt: float = 0.01, mu: float = 0.0, seed: int | None = None) -> None:
        super().__init__()
        if anneal_steps <= 0:
            raise ValueError(f"agent.noise.anneal_steps must be positive, got {anneal_steps}")
        self.size, self.sigma, self.sigma_min, self.anneal_steps = size, sigma, sigma_min, anneal_steps
        self.theta, self.dt, self.mu = theta, dt, mu
        self.rng = np.random.default_rng(seed)
        self.calls = 0
        self.reset()

    def current_sigma(self) -> float:
        frac = min(1.0, self.calls / self.anneal_steps)
        return max(self.sigma_min, self.sigma - (self.sigma - self.sigma_min) * frac)

    def __call__(self) -> np.ndarray:
        eps = self.current_sigma()
        self.state = (self.state + self.theta * (self.mu - self.state) * self.dt
                      + eps * np.sqrt(self.dt) * self.rng.standard_normal(self.size))
        self.calls += 1
        return self.state.astype(np.float32)

    def reset(self) -> None:
        self.state = np.zeros(self.size)

    def __repr__(self) -> str:
        return (f"AnnealedOUActionNoise(sigma={self.sigma}->{self.sigma_min} over {self.anneal_steps}, "
                f"theta={self.theta})")


class GaussianActionNoise(ActionNoise):
    """N(0, ε(k)²) action noise with its own generator (TD3's usual choice): plain (ε = σ) unless
    ``sigma_min`` and ``anneal_steps`` are given, then ε decays linearly from σ to σ_min over that many calls.

    Why anneal: a fixed σ of 3 N per decision keeps the quiet states near upright out of the replay buffer, so
    the critic never learns that the residual's force there only costs (docs/training.md, "DDPG in 10 minutes")."""

    def __init__(self, size: int, sigma: float, seed: int | None = None, sigma_min: float | None = None,
                 anneal_steps: int | None = None) -> None:
        super().__init__()
        self.size, self.sigma = size, sigma
        self.sigma_min, self.anneal_steps = sigma_min, anneal_steps
        self.rng = np.random.default_rng(seed)
        self.calls = 0

    def current_sigma(self) -> float:
        if self.sigma_min is None or not self.anneal_steps:
            return self.sigma
        frac = min(1.0, self.calls / self.anneal_steps)
        return max(self.sigma_min, self.sigma - (self.sigma - self.sigma_min) * frac)

    def __call__(self) -> np.ndarray:
        eps = self.current_sigma()
        self.calls += 1
        return (eps * self.rng.standard_normal(self.size)).astype(np.float32)
