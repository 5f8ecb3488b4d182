"""The controller interface shared by every control law.

A controller maps a batch of full states ``x`` (N, 6) [SI, rad] to requested cart
forces ``u`` (N,) [N], positive towards +z. The engine saturates them, in one place for every path
(:mod:`fipwc_cli.sim.kernel`): ``F = clip(u, −F_max, F_max)``, a step saturated when ``|u| ≥ F_max``; with no
limit (``F_max = None``, ``sim=unbounded``) ``F = u`` and no step is saturated.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """Anything that maps states (N, 6) to forces (N,) in newtons."""

    name: str

    def __call__(self, x: np.ndarray) -> np.ndarray: ...
