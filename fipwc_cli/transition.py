"""One environment transition: integrate, disturb, score. :func:`step_scalar` is the only copy of the step
rule; the kernels of :mod:`fipwc_cli.kernel` call it for the Monte Carlo engine, the Gymnasium env and
the training envs alike.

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
from numba.extending import register_jitable

from fipwc_cli.model.integrators import rk4_one


@register_jitable(inline="always")
def saturate_scalar(u, fmax, bounded):
    """The one saturation rule: ``F = clip(u, −F_max, F_max)`` [N] when ``bounded``, else ``u`` (``sim.F_max =
    null``). The lower bound is applied first, ``np.clip``'s order, so :func:`saturate` gives the same bits."""
    return min(max(u, -fmax), fmax) if bounded else u


def saturate(u, F_max: float | None):
    """:func:`saturate_scalar` for a float or an array ``u`` [N], with ``F_max = None`` meaning no limit."""
    if F_max is None:
        return u
    if np.ndim(u) == 0:
        return saturate_scalar(float(u), float(F_max), True)
    return np.clip(u, -F_max, F_max)


def action_to_force(a: np.ndarray, action_scale: float) -> np.ndarray:
    """The one action-to-force rule of every env and plain policy: ``u = a · action_scale`` [N]
    (``SimParams.action_scale``: ``F_max``, or 20 N with no limit). The kernel then saturates ``u`` at ``F_max``;
    ``a`` is never clipped here, so with no limit ``a = 3`` applies 60 N, and with one it saturates at ``F_max``."""
    return np.asarray(a, dtype=np.float64) * float(action_scale)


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


def observe(x: np.ndarray, bound: float) -> np.ndarray:
    """What an agent sees: the state clipped to ±bound, NaN mapped to +bound, as float32.

    Used by the Gymnasium env and by the policy controller, so a trained actor
    sees exactly the same observations in training and in the batch MC engine.
    """
    return np.nan_to_num(np.clip(x, -bound, bound), nan=bound).astype(np.float32)


@register_jitable(inline="always")  # scalars in registers: the compiler sees one straight-line step
def step_scalar(x0, x1, x2, x3, x4, x5, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi, dt, y0, y1, y2, w, fw,
                bound, div_r):
    """One run's transition (module docstring, 1-4): returns ``(x_{k+1} as 6 scalars, r_k, diverged)``.

    The only copy of the step rule: the per-step and fused chunk kernels of :mod:`fipwc_cli.kernel`
    call it, so the env and every batch path give the same bits.
    """
    s0, s1, s2, s3, s4, s5 = rk4_one(x0, x1, x2, x3, x4, x5, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi, dt)
    # Written out (no loop over a tuple): numba compiles this to straight-line code.
    s1 += y0
    s3 += y1
    s5 += y2
    bad = not (abs(s0) <= bound and abs(s1) <= bound and abs(s2) <= bound and abs(s3) <= bound
               and abs(s4) <= bound and abs(s5) <= bound)  # also catches NaN
    cost = ((((w[0] * (s0 * s0) + w[1] * (s1 * s1)) + w[2] * (s2 * s2)) + w[3] * (s3 * s3)) + w[4] * (s4 * s4)) \
        + w[5] * (s5 * s5)
    r = div_r if bad else -dt * (cost + fw * (F * F))
    return s0, s1, s2, s3, s4, s5, r, bad
