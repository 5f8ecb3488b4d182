"""The controller interface shared by every control law, and an SB3-style adapter.

A controller maps a batch of full states ``x`` (N, 6) [SI, rad] to requested cart
forces ``u`` (N,) [N], positive towards +z. The caller saturates:
``F = clip(u, −F_max, F_max)``, and counts a step as saturated when ``|u| ≥ F_max``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """Anything that maps states (N, 6) to forces (N,) in newtons."""

    name: str

    def __call__(self, x: np.ndarray) -> np.ndarray: ...


def saturate(u: np.ndarray, F_max: float) -> tuple[np.ndarray, np.ndarray]:
    """``(F, saturated)``: forces clipped to ±F_max [N] and where the limit was reached."""
    u = np.asarray(u, dtype=float)
    return np.clip(u, -F_max, F_max), np.abs(u) >= F_max


class PredictorAdapter:
    """Wrap a :class:`Controller` so SB3-style evaluation can call ``predict``.

    ``predict(obs)`` returns normalised actions ``clip(u / F_max, −1, 1)`` of shape
    (N, 1) (the env's action space) and ``None`` as the recurrent state, like
    ``stable_baselines3.common.policies.BasePolicy.predict``.
    """

    def __init__(self, controller: Controller, F_max: float) -> None:
        self.controller = controller
        self.F_max = F_max

    def predict(self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        u = self.controller(np.atleast_2d(obs))
        a = np.clip(u / self.F_max, -1.0, 1.0).astype(np.float32)[:, None]
        return (a[0] if single else a), None
