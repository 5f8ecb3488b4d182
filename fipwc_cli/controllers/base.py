"""The controller interface shared by every control law, and an SB3-style adapter.

A controller maps a batch of full states ``x`` (N, 6) [SI, rad] to requested cart
forces ``u`` (N,) [N], positive towards +z. The caller saturates:
``F = clip(u, −F_max, F_max)``, and counts a step as saturated when ``|u| ≥ F_max``.
With no limit (``F_max = None``, ``sim=unbounded``) ``F = u`` and no step is saturated.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


class ControllerError(ValueError):
    """A bad controller config; one line naming the value and the fix."""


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


class PredictorAdapter:
    """Wrap a :class:`Controller` so SB3-style evaluation can call ``predict``.

    ``predict(obs)`` returns normalised actions ``clip(u / F_max, −1, 1)`` of shape
    (N, 1) (the env's action space) and ``None`` as the recurrent state, like
    ``stable_baselines3.common.policies.BasePolicy.predict``. With ``F_max = None`` (no limit) it
    returns ``u / 20 N`` unclipped (:data:`~fipwc_cli.model.params.DEFAULT_ACTION_SCALE`), which the
    unbounded env turns back into ``F = a · 20 N = u``.
    """

    def __init__(self, controller: Controller, F_max: float | None) -> None:
        self.controller = controller
        self.F_max = F_max

    def predict(self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        u = self.controller(np.atleast_2d(obs))
        if self.F_max is None:
            from fipwc_cli.model.params import DEFAULT_ACTION_SCALE

            a = (u / DEFAULT_ACTION_SCALE).astype(np.float32)[:, None]
        else:
            a = np.clip(u / self.F_max, -1.0, 1.0).astype(np.float32)[:, None]
        return (a[0] if single else a), None
