"""One environment transition: integrate, disturb, score. Shared by the Gymnasium env
and the batch Monte Carlo engine, so both follow exactly the same rules.

Per step k, with state x_k, applied force F_k [N] and OU sample y_k:

1. ``x⁻ = RK4(x_k, F_k, dt)``            (force held over the step)
2. ``x_{k+1} = x⁻ + y_k`` on ż, φ̇, θ̇    (the disturbance enters the rate states)
3. ``r_k = −dt (Σᵢ wᵢ x_{k+1,i}² + 0.1 F_k²)``  with w = [0.1, 0.5, 1, 1, 1.2, 1]
4. divergence: if any |x_{k+1,i}| > 1e9 or is non-finite, ``r_k = −1e7`` and the run ends
   (the paper's observation-space rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fipwc_cli.model.dynamics import RATE_INDICES
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import PlantParams
from fipwc_cli.numerics import rowdot


@dataclass(frozen=True)
class RewardSpec:
    """The paper's reward (eq. 12) and divergence rule.

    Attributes:
        weights: wᵢ on the squared states [z, ż, φ, φ̇, θ, θ̇].
        force_weight: weight on F² (paper: 0.1).
        bound: divergence threshold on |xᵢ| (paper: the observation limit 1e9).
        diverged_reward: reward of the step that diverges (paper: −1e7).
    """

    weights: tuple[float, ...] = (0.1, 0.5, 1.0, 1.0, 1.2, 1.0)
    force_weight: float = 0.1
    bound: float = 1e9
    diverged_reward: float = -1e7

    def __post_init__(self) -> None:
        if len(self.weights) != 6 or not all(math.isfinite(w) and w >= 0 for w in self.weights):
            raise ValueError(f"reward.weights must be 6 non-negative numbers, got {list(self.weights)!r}")
        for name in ("force_weight", "bound", "diverged_reward"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"reward.{name} must be finite, got {getattr(self, name)!r}")

    def diverged(self, x: np.ndarray) -> np.ndarray:
        """True per run where any state is non-finite or beyond ``bound``; x (N, 6) → (N,)."""
        with np.errstate(invalid="ignore"):
            return ~np.all(np.abs(x) <= self.bound, axis=-1)

    def reward(self, x: np.ndarray, F: np.ndarray | float, dt: float, div: np.ndarray | None = None) -> np.ndarray:
        """Reward of each run for post-disturbance state x (N, 6) and applied force F [N]."""
        div = self.diverged(x) if div is None else div
        with np.errstate(over="ignore", invalid="ignore"):
            cost = rowdot(np.square(x), self.weights) + self.force_weight * np.square(F)
        return np.where(div, self.diverged_reward, -dt * cost)


def observe(x: np.ndarray, bound: float) -> np.ndarray:
    """What an agent sees: the state clipped to ±bound, NaN mapped to +bound, as float32.

    Used by the Gymnasium env and by the policy controller, so a trained actor
    sees exactly the same observations in training and in the batch MC engine.
    """
    return np.nan_to_num(np.clip(x, -bound, bound), nan=bound).astype(np.float32)


def transition(x: np.ndarray, F: np.ndarray | float, p: PlantParams, y: np.ndarray, dt: float,
               spec: RewardSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance (N, 6) states by one step; returns ``(x_next, reward (N,), diverged (N,))``.

    ``y`` (N, 3) is the OU sample added to (ż, φ̇, θ̇) after the RK4 step.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        xn = rk4_step(x, F, p, dt)
        xn[:, RATE_INDICES] += y
    div = spec.diverged(xn)
    return xn, spec.reward(xn, F, dt, div), div
