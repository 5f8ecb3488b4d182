"""Symbolic derivation of the FIPWC equations of motion (sympy).

This is the independent reference the numeric code in
:mod:`fipwc_cli.model.dynamics` is tested against. It starts from the
Lagrangian and Rayleigh dissipation function of the paper with the typos
docs/architecture.md lists fixed, and applies

    d/dt (∂𝓛/∂q̇ᵢ) − ∂𝓛/∂qᵢ + ∂R/∂q̇ᵢ = Qᵢ,   q = [z, φ, θ],  Q = [F, 0, 0].

The Lagrangian (corrected) is

    𝓛 = ½ m_c ż² + ½ m_b (ż² + 2 l ż φ̇ cosφ + l² φ̇²)
        + ½ m_t [ż² + 2 ż (L θ̇ cosθ + l φ̇ cosφ) + L² θ̇² + l² φ̇² + 2 L l θ̇ φ̇ cos(θ−φ)]
        + m_t g L (1−cosθ) − ½ k1 (L sinθ)² + m_b g l (1−cosφ) − ½ k2 (l sinφ)²
        [+ m_t g l (1−cosφ)  if tip_phi_gravity]

    R = ½ b3 ż² + ½ b2 [(ż + l φ̇ cosφ)² + l² φ̇² sin²φ]
        + ½ b1 [(ż + l φ̇ cosφ + L θ̇ cosθ)² + (l φ̇ sinφ + L θ̇ sinθ)²]
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import sympy as sp


@dataclass(frozen=True)
class Derivation:
    """Symbols and the derived ``M(q) q̈ = Q(q, q̇, F)`` system."""

    state: tuple[sp.Symbol, ...]  # z, zd, phi, phid, th, thd
    force: sp.Symbol
    params: tuple[sp.Symbol, ...]  # m_t, m_b, m_c, L, k1, k2, b1, b2, b3, g
    lagrangian: sp.Expr
    rayleigh: sp.Expr
    M: sp.Matrix
    Q: sp.Matrix
    energy: sp.Expr

    def numeric(self):
        """Lambdified ``(M(state, params), Q(state, F, params), E(state, params))`` for numpy."""
        M = sp.lambdify([self.state, self.params], self.M, "numpy")
        Q = sp.lambdify([self.state, self.force, self.params], self.Q, "numpy")
        E = sp.lambdify([self.state, self.params], self.energy, "numpy")
        return M, Q, E


@lru_cache(maxsize=2)
def derive(tip_phi_gravity: bool = False) -> Derivation:
    """Derive the equations of motion symbolically (cached; about a second)."""
    t = sp.symbols("t")
    m_t, m_b, m_c, L, k1, k2, b1, b2, b3, g = sp.symbols("m_t m_b m_c L k1 k2 b1 b2 b3 g", positive=True)
    F = sp.symbols("F", real=True)
    l = L / 2
    z, phi, th = (sp.Function(n)(t) for n in ("z", "phi", "theta"))
    zd, phid, thd = (sp.diff(v, t) for v in (z, phi, th))

    T = (sp.Rational(1, 2) * m_c * zd**2
         + sp.Rational(1, 2) * m_b * (zd**2 + 2 * l * zd * phid * sp.cos(phi) + l**2 * phid**2)
         + sp.Rational(1, 2) * m_t * (zd**2 + 2 * zd * (L * thd * sp.cos(th) + l * phid * sp.cos(phi))
                                      + L**2 * thd**2 + l**2 * phid**2
                                      + 2 * L * l * thd * phid * sp.cos(th - phi)))
    Lpot = (m_t * g * L * (1 - sp.cos(th)) - sp.Rational(1, 2) * k1 * (L * sp.sin(th)) ** 2
            + m_b * g * l * (1 - sp.cos(phi)) - sp.Rational(1, 2) * k2 * (l * sp.sin(phi)) ** 2)
    if tip_phi_gravity:
        Lpot += m_t * g * l * (1 - sp.cos(phi))
    lag = T + Lpot
    R = (sp.Rational(1, 2) * b3 * zd**2
         + sp.Rational(1, 2) * b2 * ((zd + l * phid * sp.cos(phi)) ** 2 + l**2 * phid**2 * sp.sin(phi) ** 2)
         + sp.Rational(1, 2) * b1 * ((zd + l * phid * sp.cos(phi) + L * thd * sp.cos(th)) ** 2
                                     + (l * phid * sp.sin(phi) + L * thd * sp.sin(th)) ** 2))

    q, qd = [z, phi, th], [zd, phid, thd]
    gen_force = [F, 0, 0]
    eqs = [sp.diff(sp.diff(lag, qd[i]), t) - sp.diff(lag, q[i]) + sp.diff(R, qd[i]) - gen_force[i]
           for i in range(3)]

    # Replace functions of t by plain symbols.
    zs, zds, phis, phids, ths, thds = sp.symbols("z zd phi phid theta thetad", real=True)
    zdd, phidd, thdd = sp.symbols("zdd phidd thetadd", real=True)
    subs = [(sp.diff(z, t, 2), zdd), (sp.diff(phi, t, 2), phidd), (sp.diff(th, t, 2), thdd),
            (zd, zds), (phid, phids), (thd, thds), (z, zs), (phi, phis), (th, ths)]
    eqs = [sp.expand(e.subs(subs)) for e in eqs]
    acc = [zdd, phidd, thdd]
    M = sp.Matrix(3, 3, lambda i, j: sp.diff(eqs[i], acc[j]))
    # eqs = M q̈ − Q  ⇒  Q = −(eqs at q̈ = 0)
    Q = sp.Matrix([-e.subs({a: 0 for a in acc}) for e in eqs])
    Tsym = T.subs(subs)
    Vsym = -Lpot.subs(subs)
    return Derivation(
        state=(zs, zds, phis, phids, ths, thds), force=F,
        params=(m_t, m_b, m_c, L, k1, k2, b1, b2, b3, g),
        lagrangian=lag.subs(subs), rayleigh=R.subs(subs), M=M, Q=Q, energy=Tsym + Vsym,
    )
