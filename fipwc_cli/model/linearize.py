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
    """Return (M₀, D, K), each 3×3, for a single (unbatched) plant."""
    l, L, mt = p.l, p.L, p.m_t
    mbt = p.m_b + mt
    m_phi = mbt if p.tip_phi_gravity else p.m_b
    b1, b2, b3 = (p.nominal_of(n) for n in ("b1", "b2", "b3"))
    k1, k2 = p.nominal_of("k1"), p.nominal_of("k2")
    M0 = np.array([[p.total_mass, mbt * l, mt * L],
                   [mbt * l, mbt * l**2, mt * L * l],
                   [mt * L, mt * L * l, mt * L**2]])
    D = np.array([[b1 + b2 + b3, (b1 + b2) * l, b1 * L],
                  [(b1 + b2) * l, (b1 + b2) * l**2, b1 * L * l],
                  [b1 * L, b1 * L * l, b1 * L**2]])
    K = np.diag([0.0, k2 * l**2 - m_phi * p.g * l, k1 * L**2 - mt * p.g * L])
    return M0, D, K


def linearize(p: PlantParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time ``(A, B)`` of ``ẋ = A x + B F`` about x = 0; A is 6×6, B is 6×1."""
    M0, D, K = linear_matrices(p)
    Minv = np.linalg.inv(M0)
    A = np.zeros((6, 6))
    A[_POS, _VEL] = 1.0
    A[np.ix_(_VEL, _POS)] = -Minv @ K
    A[np.ix_(_VEL, _VEL)] = -Minv @ D
    B = np.zeros((6, 1))
    B[_VEL, 0] = Minv @ np.array([1.0, 0.0, 0.0])
    return A, B


def open_loop_stable(p: PlantParams, tol: float = 1e-9) -> np.ndarray:
    """True where the linearisation of each run has no eigenvalue with Re > tol.

    The cart position is a pure integrator (eigenvalue 0), which is counted as
    stable (marginal). Works on batched params (returns shape (N,)) or a single plant.
    """
    n = p.batch_size
    if n is None:
        return np.asarray(np.max(np.linalg.eigvals(linearize(p)[0]).real) <= tol)
    # One small eigen-problem per run: vectorised by stacking the A matrices.
    As = np.stack([linearize(p.run(i))[0] for i in range(n)])
    return np.max(np.linalg.eigvals(As).real, axis=1) <= tol
