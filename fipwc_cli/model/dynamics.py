r"""THE one copy of the FIPWC physics, batched over runs.

State (SI units, angles in rad), shape (N, 6)::

    x = [z, ż, φ, φ̇, θ, θ̇]

``z`` is the cart position (positive to the right), ``φ`` the beam-midpoint
angle and ``θ`` the tip angle, both measured from the upward vertical, positive
when the pendulum leans towards +z. ``F`` is the horizontal force on the cart
[N], positive towards +z.

Generalised coordinates ``q = [z, φ, θ]``. From the Lagrangian (paper eq. 1,
typos fixed, see DESIGN.md) and the Rayleigh function (eq. 2), Euler-Lagrange
gives ``M(q) q̈ = Q(q, q̇, F)`` with

.. math::

    M = \begin{bmatrix}
          m_c+m_b+m_t      & (m_b+m_t) l\cos\phi     & m_t L\cos\theta \\
          (m_b+m_t) l\cos\phi & (m_b+m_t) l^2        & m_t L l\cos(\theta-\phi) \\
          m_t L\cos\theta  & m_t L l\cos(\theta-\phi) & m_t L^2
        \end{bmatrix}

    Q_z = F + (m_b+m_t) l \dot\phi^2 \sin\phi + m_t L \dot\theta^2 \sin\theta
          - (b_1+b_2+b_3)\dot z - (b_1+b_2) l\dot\phi\cos\phi - b_1 L\dot\theta\cos\theta

    Q_\phi = m_t L l \dot\theta^2 \sin(\theta-\phi) - \tfrac12 k_2 l^2 \sin 2\phi + m_\phi g l \sin\phi
          - (b_1+b_2) l\dot z\cos\phi - (b_1+b_2) l^2\dot\phi - b_1 L l\dot\theta\cos(\theta-\phi)

    Q_\theta = -m_t L l \dot\phi^2 \sin(\theta-\phi) - \tfrac12 k_1 L^2 \sin 2\theta + m_t g L \sin\theta
          - b_1 L\dot z\cos\theta - b_1 L l\dot\phi\cos(\theta-\phi) - b_1 L^2\dot\theta

with ``m_φ = m_b`` (paper) or ``m_b + m_t`` (``tip_phi_gravity``). The 3×3
symmetric system is solved in closed form (adjugate / determinant), so one
call costs a few hundred flops per run and has no Python loop. The symbolic
reference that these expressions are tested against is
:mod:`fipwc_cli.model.derivation`.
"""

from __future__ import annotations

import numpy as np

from fipwc_cli.model.params import PlantParams

# State indices, so code reads as physics rather than as magic numbers.
Z, ZD, PHI, PHID, TH, THD = range(6)
RATE_INDICES = (ZD, PHID, THD)  # ż, φ̇, θ̇: where the OU disturbances enter


def mass_entries(x: np.ndarray, p: PlantParams) -> tuple[np.ndarray | float, ...]:
    """The six distinct entries ``(M_zz, M_zφ, M_zθ, M_φφ, M_φθ, M_θθ)`` of the symmetric M(q)."""
    phi, th = x[:, PHI], x[:, TH]
    mbt = p.m_b + p.m_t
    return (p.total_mass, mbt * p.l * np.cos(phi), p.m_t * p.L * np.cos(th),
            mbt * p.l**2, p.m_t * p.L * p.l * np.cos(th - phi), p.m_t * p.L**2)


def mass_matrix(x: np.ndarray, p: PlantParams) -> np.ndarray:
    """M(q) of ``M q̈ = Q``, shape (N, 3, 3) for x of shape (N, 6) [kg, kg·m, kg·m²]."""
    x = np.atleast_2d(x)
    a, b, c, d, e, f = (np.broadcast_to(v, (x.shape[0],)) for v in mass_entries(x, p))
    return np.stack([np.stack([a, b, c], -1), np.stack([b, d, e], -1), np.stack([c, e, f], -1)], -2)


def generalized_forces(x: np.ndarray, F: np.ndarray | float, p: PlantParams) -> np.ndarray:
    """Q(q, q̇, F) of ``M q̈ = Q``, shape (N, 3) [N, N·m, N·m] (see module docstring)."""
    x = np.atleast_2d(x)
    zd, phi, phid, th, thd = x[:, ZD], x[:, PHI], x[:, PHID], x[:, TH], x[:, THD]
    l, L, mt = p.l, p.L, p.m_t
    mbt = p.m_b + mt
    m_phi = mbt if p.tip_phi_gravity else p.m_b
    b1, b2, b3 = p.b1, p.b2, p.b3
    cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    d = th - phi
    cd, sd = np.cos(d), np.sin(d)
    b12 = b1 + b2
    q = np.empty((x.shape[0], 3))
    q[:, 0] = (F + mbt * l * phid**2 * sphi + mt * L * thd**2 * sth
               - (b12 + b3) * zd - b12 * l * phid * cphi - b1 * L * thd * cth)
    q[:, 1] = (mt * L * l * thd**2 * sd - k_sin2(p.k2, l, phi) + m_phi * p.g * l * sphi
               - b12 * l * zd * cphi - b12 * l**2 * phid - b1 * L * l * thd * cd)
    q[:, 2] = (-mt * L * l * phid**2 * sd - k_sin2(p.k1, L, th) + mt * p.g * L * sth
               - b1 * L * zd * cth - b1 * L * l * phid * cd - b1 * L**2 * thd)
    return q


def k_sin2(k: np.ndarray | float, r: float, angle: np.ndarray) -> np.ndarray:
    """Spring torque ``d/dα [½ k (r sin α)²] = ½ k r² sin 2α`` [N·m]."""
    return 0.5 * k * r**2 * np.sin(2.0 * angle)


def solve3_sym(m: tuple | np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the batched symmetric 3×3 systems ``m @ y = b`` in closed form.

    ``m`` is either an (N, 3, 3) array or the six entries of :func:`mass_entries`;
    b has shape (N, 3). Uses the adjugate: ``y = adj(m) b / det(m)``.
    Faster than ``np.linalg.solve`` for tiny systems because it has no LAPACK
    call per run, and exact enough since M is well conditioned (it is a
    positive-definite kinetic-energy matrix).
    """
    if isinstance(m, np.ndarray):
        m = (m[:, 0, 0], m[:, 0, 1], m[:, 0, 2], m[:, 1, 1], m[:, 1, 2], m[:, 2, 2])
    a, bb, c, d, e, f = m
    # cofactors of the symmetric matrix [[a b c] [b d e] [c e f]]
    A = d * f - e * e
    B = c * e - bb * f
    C = bb * e - c * d
    D = a * f - c * c
    E = bb * c - a * e
    Fc = a * d - bb * bb
    det = a * A + bb * B + c * C
    r0, r1, r2 = b[:, 0], b[:, 1], b[:, 2]
    y = np.empty_like(b)
    y[:, 0] = (A * r0 + B * r1 + C * r2) / det
    y[:, 1] = (B * r0 + D * r1 + E * r2) / det
    y[:, 2] = (C * r0 + E * r1 + Fc * r2) / det
    return y


def xdot(x: np.ndarray, F: np.ndarray | float, p: PlantParams) -> np.ndarray:
    """State derivative ``ẋ = f(x, F)`` for x of shape (N, 6) (or (6,)), F in N.

    Returns ``[ż, z̈, φ̇, φ̈, θ̇, θ̈]`` with the same leading shape as ``x``.
    ``p``'s uncertain fields broadcast against the batch (floats or (N,) arrays).
    """
    single = np.ndim(x) == 1
    x2 = np.atleast_2d(np.asarray(x, dtype=float))
    qdd = solve3_sym(mass_entries(x2, p), generalized_forces(x2, F, p))
    out = np.empty_like(x2)
    out[:, Z], out[:, PHI], out[:, TH] = x2[:, ZD], x2[:, PHID], x2[:, THD]
    out[:, ZD], out[:, PHID], out[:, THD] = qdd[:, 0], qdd[:, 1], qdd[:, 2]
    return out[0] if single else out


def energy(x: np.ndarray, p: PlantParams) -> np.ndarray:
    """Total mechanical energy ``T + V`` [J], shape (N,), with ``V = 0`` upright.

    ``V = -m_t g L (1-cosθ) - m_φ g l (1-cosφ) + ½ k1 (L sinθ)² + ½ k2 (l sinφ)²``.
    Without damping and force it is conserved; with damping and ``F = 0`` it
    never increases (``dE/dt = F ż - 2 R ≤ 0``).
    """
    x = np.atleast_2d(x)
    qd = x[:, [ZD, PHID, THD]]
    m = mass_matrix(x, p)
    T = 0.5 * np.einsum("ni,nij,nj->n", qd, m, qd)
    phi, th = x[:, PHI], x[:, TH]
    m_phi = p.m_b + p.m_t if p.tip_phi_gravity else p.m_b
    V = (-p.m_t * p.g * p.L * (1 - np.cos(th)) - m_phi * p.g * p.l * (1 - np.cos(phi))
         + 0.5 * p.k1 * (p.L * np.sin(th)) ** 2 + 0.5 * p.k2 * (p.l * np.sin(phi)) ** 2)
    return T + V
