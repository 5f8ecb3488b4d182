"""Test helpers: drive the Gymnasium env with a batch controller, as SB3's ``predict`` would."""

from __future__ import annotations

import numpy as np

from fipwc_cli.model.params import DEFAULT_ACTION_SCALE


class PredictorAdapter:
    """Wrap a controller (states (N, 6) → forces (N,) [N]) so an env loop can call ``predict(obs)``.

    It returns normalised actions ``clip(u / F_max, −1, 1)`` of shape (N, 1) (the env's action space) and
    None as the recurrent state, like SB3's ``BasePolicy.predict``. With ``F_max = None`` (no limit) it returns
    ``u / 20 N`` unclipped, which the unbounded env turns back into ``F = a · 20 N = u``.
    """

    def __init__(self, controller, F_max: float | None) -> None:
        self.controller = controller
        self.F_max = F_max

    def predict(self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        u = self.controller(np.atleast_2d(obs))
        if self.F_max is None:
            a = (u / DEFAULT_ACTION_SCALE).astype(np.float32)[:, None]
        else:
            a = np.clip(u / self.F_max, -1.0, 1.0).astype(np.float32)[:, None]
        return (a[0] if single else a), None


def _scenario(sim, reward):
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.model.params import PlantParams
    from fipwc_cli.sim.scenario import Scenario

    return Scenario(PlantParams(), OUDisturbance(), Uncertainty(), sim, reward)


def load_policy(path, sim, reward, **kw):
    """``load_policy_controller`` with a residual's base law built on the nominal plant (as the CLI does)."""
    from fipwc_cli.controllers.policy import load_policy_controller
    from fipwc_cli.controllers.registry import build

    sc = _scenario(sim, reward)
    return load_policy_controller(path, sim, reward, build_base=lambda c: build(c, sc), **kw)


def from_model(model, sim, reward, source: str = ""):
    """``controller_from_model`` with a residual's base law built on the nominal plant."""
    from fipwc_cli.builders import policy_from_model

    return policy_from_model(model, _scenario(sim, reward), source)
