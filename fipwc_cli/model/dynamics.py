r"""THE one copy of the FIPWC physics, batched over runs.

State (SI units, angles in rad), shape (N, 6)::

    x = [z, ż, φ, φ̇, θ, θ̇]

``z`` is the cart position (positive to the right), ``φ`` the beam-midpoint
angle and ``θ`` the tip angle, both measured from the upward vertical, positive
when the pendulum leans towards +z. ``F`` is the horizontal force on the cart
[N], positive towards +z.

Generalised coordinates ``q = [z, φ, θ]``. From the Lagrangian (paper eq. 1,
typos fixed, see docs/architecture.md) and the Rayleigh function (eq. 2), Euler-Lagrange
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
symmetric system is solved in closed form (adjugate / determinant): a few
hundred flops per run. The symbolic reference that these expressions are tested
against is :mod:`fipwc_cli.model.derivation`.

**One source, two engines.** The expressions live once, in the scalar-style
functions ``mass_entries_s``, ``forces_s``, ``solve3_s`` and ``accel_s``. They are
``numba.extending.register_jitable``: called from Python on numpy arrays they run
vectorised (numpy ufuncs), and called from the compiled RK4 kernel in
:mod:`fipwc_cli.model.integrators` they are compiled by numba for one run at a
time. There is no second copy of the physics.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from fipwc_cli.model.params import PlantParams

# State indices, so code reads as physics rather than as magic numbers.
Z, ZD, PHI, PHID, TH, THD = range(6)
RATE_INDICES = (ZD, PHID, THD)  # ż, φ̇, θ̇: where the OU disturbances enter


@register_jitable
def trig_s(phi, th):
    """``(cos φ, sin φ, cos θ, sin θ, cos(θ−φ), sin(θ−φ))``, the last two by the angle-difference
    identities so one RK4 stage costs four transcendental calls instead of eight."""
    cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    return cphi, sphi, cth, sth, cth * cphi + sth * sphi, sth * cphi - cth * sphi


@register_jitable
def mass_entries_s(cphi, cth, cd, m_t, m_b, m_c, L):
    """The six distinct entries ``(M_zz, M_zφ, M_zθ, M_φφ, M_φθ, M_θθ)`` of the symmetric M(q)."""
    l = 0.5 * L
    mbt = m_b + m_t
    one = 1.0 + 0.0 * cphi  # broadcasts the constant entries to the batch shape
    return ((m_c + m_b + m_t) * one, mbt * l * cphi, m_t * L * cth,
            mbt * l * l * one, m_t * L * l * cd, m_t * L * L * one)


@register_jitable
def forces_s(zd, phid, thd, cphi, sphi, cth, sth, cd, sd, F, k1, k2, b1, b2, b3, m_t, m_b, L, g, m_phi):
    """``Q = (Q_z, Q_φ, Q_θ)`` of ``M q̈ = Q`` [N, N·m, N·m] (module docstring), from the trig values."""
    l = 0.5 * L
    mbt = m_b + m_t
    b12 = b1 + b2
    qz = (F + mbt * l * phid * phid * sphi + m_t * L * thd * thd * sth
          - (b12 + b3) * zd - b12 * l * phid * cphi - b1 * L * thd * cth)
    # The spring torque d/dα [½ k (r sin α)²] = ½ k r² sin 2α = k r² sin α cos α.
    qphi = (m_t * L * l * thd * thd * sd - k2 * l * l * sphi * cphi + m_phi * g * l * sphi
            - b12 * l * zd * cphi - b12 * l * l * phid - b1 * L * l * thd * cd)
    qth = (-m_t * L * l * phid * phid * sd - k1 * L * L * sth * cth + m_t * g * L * sth
           - b1 * L * zd * cth - b1 * L * l * phid * cd - b1 * L * L * thd)
    return qz, qphi, qth


@register_jitable
def solve3_s(a, b, c, d, e, f, r0, r1, r2):
    """Solve ``[[a b c] [b d e] [c e f]] y = r`` by the adjugate: ``y = adj(M) r / det(M)``.

    M is the positive-definite kinetic-energy matrix, so it is well conditioned and
    the closed form is exact enough; it avoids a LAPACK call per run.
    """
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    D = a * f - c * c
    E = b * c - a * e
    Fc = a * d - b * b
    inv = 1.0 / (a * A + b * B + c * C)
    return ((A * r0 + B * r1 + C * r2) * inv, (B * r0 + D * r1 + E * r2) * inv,
            (C * r0 + E * r1 + Fc * r2) * inv)


@register_jitable
def accel_s(zd, phi, phid, th, thd, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi):
    """Generalised accelerations ``(z̈, φ̈, θ̈)`` = M(q)⁻¹ Q(q, q̇, F)."""
    cphi, sphi, cth, sth, cd, sd = trig_s(phi, th)
    a, b, c, d, e, f = mass_entries_s(cphi, cth, cd, m_t, m_b, m_c, L)
    r0, r1, r2 = forces_s(zd, phid, thd, cphi, sphi, cth, sth, cd, sd, F, k1, k2, b1, b2, b3,
                          m_t, m_b, L, g, m_phi)
    return solve3_s(a, b, c, d, e, f, r0, r1, r2)


def m_phi_of(p: PlantParams) -> float:
    """Mass whose gravity acts on φ: ``m_b``, or ``m_b + m_t`` with ``tip_phi_gravity``."""
    return p.m_b + p.m_t if p.tip_phi_gravity else p.m_b


def plant_constants(p: PlantParams, dt: float) -> np.ndarray:
    """The plant's fixed constants as the numba kernels take them: ``[m_t, m_b, m_c, L, g, m_φ, dt]`` (7,) float64
    [kg, kg, kg, m, m/s², kg, s]; ``m_φ`` is :func:`m_phi_of`'s gravity mass of the φ link."""
    return np.array([p.m_t, p.m_b, p.m_c, p.L, p.g, m_phi_of(p), dt], dtype=np.float64)


def mass_entries(x: np.ndarray, p: PlantParams) -> tuple[np.ndarray, ...]:
    """The six distinct entries of M(q) for states x (N, 6), each of shape (N,)."""
    x = np.atleast_2d(x)
    cphi, _, cth, _, cd, _ = trig_s(x[:, PHI], x[:, TH])
    return mass_entries_s(cphi, cth, cd, p.m_t, p.m_b, p.m_c, p.L)


def mass_matrix(x: np.ndarray, p: PlantParams) -> np.ndarray:
    """M(q) of ``M q̈ = Q``, shape (N, 3, 3) for x of shape (N, 6) [kg, kg·m, kg·m²]."""
    a, b, c, d, e, f = mass_entries(x, p)
    return np.stack([np.stack([a, b, c], -1), np.stack([b, d, e], -1), np.stack([c, e, f], -1)], -2)


def generalized_forces(x: np.ndarray, F: np.ndarray | float, p: PlantParams) -> np.ndarray:
    """Q(q, q̇, F) of ``M q̈ = Q``, shape (N, 3) [N, N·m, N·m] (see module docstring)."""
    x = np.atleast_2d(x)
    q = forces_s(x[:, ZD], x[:, PHID], x[:, THD], *trig_s(x[:, PHI], x[:, TH]), F,
                 p.k1, p.k2, p.b1, p.b2, p.b3, p.m_t, p.m_b, p.L, p.g, m_phi_of(p))
    return np.stack(np.broadcast_arrays(*q), -1)


def solve3_sym(m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve the batched symmetric 3×3 systems ``m @ y = b``; m (N, 3, 3), b (N, 3)."""
    y = solve3_s(m[:, 0, 0], m[:, 0, 1], m[:, 0, 2], m[:, 1, 1], m[:, 1, 2], m[:, 2, 2],
                 b[:, 0], b[:, 1], b[:, 2])
    return np.stack(y, -1)


def xdot(x: np.ndarray, F: np.ndarray | float, p: PlantParams) -> np.ndarray:
    """State derivative ``ẋ = f(x, F)`` for x of shape (N, 6) (or (6,)), F in N.

    Returns ``[ż, z̈, φ̇, φ̈, θ̇, θ̈]`` with the same leading shape as ``x``.
    ``p``'s uncertain fields broadcast against the batch (floats or (N,) arrays).
    """
    single = np.ndim(x) == 1
    x2 = np.atleast_2d(np.asarray(x, dtype=float))
    zdd, phidd, thdd = accel_s(x2[:, ZD], x2[:, PHI], x2[:, PHID], x2[:, TH], x2[:, THD], F,
                               p.k1, p.k2, p.b1, p.b2, p.b3, p.m_t, p.m_b, p.m_c, p.L, p.g, m_phi_of(p))
    out = np.empty_like(x2)
    out[:, Z], out[:, PHI], out[:, TH] = x2[:, ZD], x2[:, PHID], x2[:, THD]
    out[:, ZD], out[:, PHID], out[:, THD] = zdd, phidd, thdd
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
    V = (-p.m_t * p.g * p.L * (1 - np.cos(th)) - m_phi_of(p) * p.g * p.l * (1 - np.cos(phi))
         + 0.5 * p.k1 * (p.L * np.sin(th)) ** 2 + 0.5 * p.k2 * (p.l * np.sin(phi)) ** 2)
    return T + V
