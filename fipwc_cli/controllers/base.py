"""The controller interface shared by every control law, and the saturation rule as numpy.

A controller maps a batch of full states ``x`` (N, 6) [SI, rad] to requested cart
forces ``u`` (N,) [N], positive towards +z. The caller saturates:
``F = clip(u, −F_max, F_max)``, and counts a step as saturated when ``|u| ≥ F_max``.
With no limit (``F_max = None``, ``sim=unbounded``) ``F = u`` and no step is saturated.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from fipwc_cli.errors import ControllerError  # noqa: F401  (re-exported)


@runtime_checkable
class Controller(Protocol):
    """Anything that maps states (N, 6) to forces (N,) in newtons."""

    name: str

    def __call__(self, x: np.ndarray) -> np.ndarray: ...


def saturate(u: np.ndarray, F_max: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``(F, saturated)``: forces clipped to ±F_max [N] and where the limit was reached.

    ``F_max = None`` is no limit: ``F = u`` (a copy, bit for bit) and ``saturated`` is all False.
    """
    u = np.asarray(u, dtype=float)
    if F_max is None:
        return u.copy(), np.zeros(u.shape, dtype=bool)
    return np.clip(u, -F_max, F_max), np.abs(u) >= F_max
