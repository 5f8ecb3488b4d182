"""Linearisation of the FIPWC about the upright equilibrium x = 0, F = 0.

About q = 0 the equations ``M(q) q̈ = Q`` become ``M₀ q̈ + D q̇ + K q = B₀ F`` with

    M₀ = M(0),   K = diag(0, k2 l² − m_φ g l, k1 L² − m_t g L),   B₀ = [1, 0, 0]ᵀ,
    D  = [[b1+b2+b3, (b1+b2) l, b1 L], [(b1+b2) l, (b1+b2) l², b1 L l], [b1 L, b1 L l, b1 L²]]

(``D`` is the Hessian of the Rayleigh function at 0). In state order
``x = [z, ż, φ, φ̇, θ, θ̇]`` this gives ``ẋ = A x + B F``. The result is derived
independently of :mod:`fipwc_cli.model.dynamics` and tested against its finite
differences.
"""

from __future__ import annotations

import numpy as np

from fipwc_cli.model.params import PlantParams

_POS = [0, 2, 4]  # z, φ, θ in the state vector
_VEL = [1, 3, 5]  # ż, φ̇, θ̇


def linear_matrices(p: PlantParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (M₀ (3, 3), D (..., 3, 3), K (..., 3, 3)); ``...`` is () or the batch (N,)."""
    l, L, mt = p.l, p.L, p.m_t
    mbt = p.m_b + mt
    m_phi = mbt if p.tip_phi_gravity else p.m_b
    b1, b2, b3, k1, k2 = np.broadcast_arrays(*(np.asarray(getattr(p, n), dtype=float)
                                              for n in ("b1", "b2", "b3", "k1", "k2")))
    M0 = np.array([[p.total_mass, mbt * l, mt * L],
                   [mbt * l, mbt * l**2, mt * L * l],
                   [mt * L, mt * L * l, mt * L**2]])
    b12 = b1 + b2
    D = np.stack([np.stack([b12 + b3, b12 * l, b1 * L], -1),
                  np.stack([b12 * l, b12 * l**2, b1 * L * l], -1),
                  np.stack([b1 * L, b1 * L * l, b1 * L**2], -1)], -2)
    zero = np.zeros_like(k1)
    K = np.stack([np.stack([zero, zero, zero], -1),
                  np.stack([zero, k2 * l**2 - m_phi * p.g * l, zero], -1),
                  np.stack([zero, zero, k1 * L**2 - mt * p.g * L], -1)], -2)
    return M0, D, K


def linearize(p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``(A, B)`` of ``ẋ = A x + B F`` about x = 0.

    A is 6×6 (or (N, 6, 6) for batched params), B is 6×1 (it does not depend on
    the uncertain parameters).
    """
    M0, D, K = linear_matrices(p)
    Minv = np.linalg.inv(M0)
    A = np.zeros((*D.shape[:-2], 6, 6))
    A[..., _POS, _VEL] = 1.0
    A[..., 3 * [_VEL[0]] + 3 * [_VEL[1]] + 3 * [_VEL[2]], 3 * _POS] = (-Minv @ K).reshape(*D.shape[:-2], 9)
    A[..., 3 * [_VEL[0]] + 3 * [_VEL[1]] + 3 * [_VEL[2]], 3 * _VEL] = (-Minv @ D).reshape(*D.shape[:-2], 9)
    B = np.zeros((6, 1))
    B[_VEL, 0] = Minv @ np.array([1.0, 0.0, 0.0])
    return A, B


def open_loop_stable(p: PlantParams, tol: float = 1e-9) -> np.ndarray:
    """True where the linearisation of each run has no eigenvalue with Re > tol.

    The cart position is a pure integrator (eigenvalue 0), which is counted as
    stable (marginal). Works on batched params (returns shape (N,)) or a single plant.
    """
    A, _ = linearize(p)
    return np.max(np.linalg.eigvals(A).real, axis=-1) <= tol
