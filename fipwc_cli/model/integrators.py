"""Fixed-step integrators. The force is held constant over the step (zero-order hold),
as GNCPy's ``rk4`` does in the paper.

:func:`rk4_one` is the only RK4 in the package: one run, compiled by numba, calling the
physics of :mod:`fipwc_cli.model.dynamics` (``accel_s``). :func:`rk4_step` loops it over a
batch (used by the tests and the linear-algebra checks); the transition kernel in
:mod:`fipwc_cli.transition`, which the Gymnasium env and the batch MC engine share, inlines it.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fipwc_cli.model.dynamics import accel_s, m_phi_of
from fipwc_cli.model.params import PlantParams


@register_jitable
def _f(z, zd, phi, phid, th, thd, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi):
    """ẋ for one run, as a tuple (scalars stay in registers)."""
    zdd, phidd, thdd = accel_s(zd, phi, phid, th, thd, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi)
    return zd, zdd, phid, phidd, thd, thdd


@register_jitable
def rk4_one(x0, x1, x2, x3, x4, x5, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi, dt):
    """One RK4 step of one run, as a 6-tuple: the only RK4 in the package (used by every kernel)."""
    P = (F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi)
    h = 0.5 * dt
    a0, a1, a2, a3, a4, a5 = _f(x0, x1, x2, x3, x4, x5, *P)
    b0, b1_, b2_, b3_, b4, b5 = _f(x0 + h * a0, x1 + h * a1, x2 + h * a2, x3 + h * a3, x4 + h * a4,
                                   x5 + h * a5, *P)
    c0, c1, c2, c3, c4, c5 = _f(x0 + h * b0, x1 + h * b1_, x2 + h * b2_, x3 + h * b3_, x4 + h * b4,
                                x5 + h * b5, *P)
    d0, d1, d2, d3, d4, d5 = _f(x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3, x4 + dt * c4,
                                x5 + dt * c5, *P)
    w = dt / 6.0
    return (x0 + w * (a0 + 2.0 * b0 + 2.0 * c0 + d0), x1 + w * (a1 + 2.0 * b1_ + 2.0 * c1 + d1),
            x2 + w * (a2 + 2.0 * b2_ + 2.0 * c2 + d2), x3 + w * (a3 + 2.0 * b3_ + 2.0 * c3 + d3),
            x4 + w * (a4 + 2.0 * b4 + 2.0 * c4 + d4), x5 + w * (a5 + 2.0 * b5 + 2.0 * c5 + d5))


@njit(cache=True)
def _rk4_kernel(x, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi, dt, out):  # pragma: no cover - jit
    for i in range(x.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = rk4_one(
            x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], F[i], k1[i], k2[i], b1[i], b2[i], b3[i],
            m_t, m_b, m_c, L, g, m_phi, dt)
    return out


def per_run(v, n: int) -> np.ndarray:
    """``v`` (a scalar or an (n,) array) as a contiguous float64 array of length n."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)))


def rk4_step(x: np.ndarray, F: np.ndarray | float, p: PlantParams, dt: float) -> np.ndarray:
    """One classic 4th-order Runge-Kutta step of ``ẋ = f(x, F)`` with F [N] held over ``dt`` [s].

    Local error O(dt⁵), global error O(dt⁴). Works on (6,) or (N, 6) states; the
    uncertain parameters and F broadcast over the runs.
    """
    single = np.ndim(x) == 1
    x2 = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
    n = x2.shape[0]
    out = np.empty_like(x2)
    _rk4_kernel(x2, per_run(F, n), per_run(p.k1, n), per_run(p.k2, n), per_run(p.b1, n),
                per_run(p.b2, n), per_run(p.b3, n), float(p.m_t), float(p.m_b), float(p.m_c), float(p.L),
                float(p.g), float(m_phi_of(p)), float(dt), out)
    return out[0] if single else out


def rk4_integrate(x0: np.ndarray, F: np.ndarray | float, p: PlantParams, dt: float, steps: int) -> np.ndarray:
    """``steps`` RK4 steps from ``x0`` with a constant force; returns the final state."""
    x = np.asarray(x0, dtype=float)
    for _ in range(steps):
        x = rk4_step(x, F, p, dt)
    return x
