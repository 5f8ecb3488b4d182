"""Fixed-step integrators. The force is held constant over the step (zero-order hold),
as GNCPy's ``rk4`` does in the paper.

:func:`rk4_step` runs a numba-compiled kernel that loops over runs and calls the
physics of :mod:`fipwc_cli.model.dynamics` (``accel_s``) one run at a time; it is
the only RK4 in the package and serves the Gymnasium env (N = 1) and the batch
MC engine alike.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fipwc_cli.model.dynamics import accel_s, m_phi_of
from fipwc_cli.model.params import PlantParams


@njit(cache=True)
def _rk4_kernel(x, F, k1, k2, b1, b2, b3, m_t, m_b, m_c, L, g, m_phi, dt, out):  # pragma: no cover - jit
    n = x.shape[0]
    s = np.empty(6)
    ks = np.empty((4, 6))
    for i in range(n):
        for stage in range(4):
            if stage == 0:
                for j in range(6):
                    s[j] = x[i, j]
            else:
                h = dt if stage == 3 else 0.5 * dt
                for j in range(6):
                    s[j] = x[i, j] + h * ks[stage - 1, j]
            zdd, phidd, thdd = accel_s(s[1], s[2], s[3], s[4], s[5], F[i], k1[i], k2[i], b1[i], b2[i], b3[i],
                                       m_t, m_b, m_c, L, g, m_phi)
            ks[stage, 0] = s[1]
            ks[stage, 1] = zdd
            ks[stage, 2] = s[3]
            ks[stage, 3] = phidd
            ks[stage, 4] = s[5]
            ks[stage, 5] = thdd
        for j in range(6):
            out[i, j] = x[i, j] + (dt / 6.0) * (ks[0, j] + 2.0 * ks[1, j] + 2.0 * ks[2, j] + ks[3, j])
    return out


def _per_run(v, n: int) -> np.ndarray:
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
    _rk4_kernel(x2, _per_run(F, n), _per_run(p.k1, n), _per_run(p.k2, n), _per_run(p.b1, n),
                _per_run(p.b2, n), _per_run(p.b3, n), float(p.m_t), float(p.m_b), float(p.m_c), float(p.L),
                float(p.g), float(m_phi_of(p)), float(dt), out)
    return out[0] if single else out


def rk4_integrate(x0: np.ndarray, F: np.ndarray | float, p: PlantParams, dt: float, steps: int) -> np.ndarray:
    """``steps`` RK4 steps from ``x0`` with a constant force; returns the final state."""
    x = np.asarray(x0, dtype=float)
    for _ in range(steps):
        x = rk4_step(x, F, p, dt)
    return x
