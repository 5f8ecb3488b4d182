"""Fixed-step integrators. The force is held constant over the step (zero-order hold),
as GNCPy's ``rk4`` does in the paper."""

from __future__ import annotations

import numpy as np

from fipwc_cli.model.dynamics import xdot
from fipwc_cli.model.params import PlantParams


def rk4_step(x: np.ndarray, F: np.ndarray | float, p: PlantParams, dt: float) -> np.ndarray:
    """One classic 4th-order Runge-Kutta step of ``ẋ = f(x, F)`` with F held over ``dt`` [s].

    Local error O(dt⁵), global error O(dt⁴). Works on (6,) or (N, 6) states.
    """
    k1 = xdot(x, F, p)
    k2 = xdot(x + 0.5 * dt * k1, F, p)
    k3 = xdot(x + 0.5 * dt * k2, F, p)
    k4 = xdot(x + dt * k3, F, p)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_integrate(x0: np.ndarray, F: np.ndarray | float, p: PlantParams, dt: float, steps: int) -> np.ndarray:
    """``steps`` RK4 steps from ``x0`` with a constant force; returns the final state."""
    x = np.asarray(x0, dtype=float)
    for _ in range(steps):
        x = rk4_step(x, F, p, dt)
    return x
