r"""A small nonlinear state-feedback law with bounded, periodic angle terms (``controller=nonlinear``).

    F = p₀ sin φ + p₁ φ̇ cos φ + p₂ sin θ + p₃ θ̇ cos θ + p₄ φ̇ + p₅ θ̇ + p₆ z + p₇ ż
        + p₈ sin φ (1 + cos φ)/2 + p₉ sin θ (1 + cos θ)/2                           [N]

with x = [z, ż, φ, φ̇, θ, θ̇] (m, m/s, rad, rad/s), angles from the upward vertical, positive
towards +z, and F the cart force, positive towards +z (positive p₀ pushes towards the lean).
The caller saturates F at F_max.

Why these terms: a cart acceleration torques the pendulum in proportion to cos φ, so
``φ̇ cos φ`` damps the swing near upright *and* when hanging down (where the sign must flip);
``sin φ`` is φ near upright but bounded and periodic, so a pendulum knocked over by the ż drift
is not chased around with ever larger forces; the ``(1 + cos φ)/2`` terms act only near upright
(balance hard there, let a fallen pendulum lie). The 10 coefficients are tuned by CMA-ES on the
MC mean (:mod:`fipwc_cli.tune.nonlinear_cma`).

Each row may carry its own coefficients (``params`` of shape (N, 10)), so a whole CMA-ES
population is evaluated as one batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.errors import ControllerError

NAMES = ("sin_phi", "phidot_cos_phi", "sin_theta", "thetadot_cos_theta", "phidot", "thetadot", "z", "zdot",
         "sin_phi_up", "sin_theta_up")


def terms(x: np.ndarray) -> list[np.ndarray]:
    """The law's 10 terms for states (N, 6), in NAMES order."""
    sp, cp, st, ct = np.sin(x[:, 2]), np.cos(x[:, 2]), np.sin(x[:, 4]), np.cos(x[:, 4])
    return [sp, x[:, 3] * cp, st, x[:, 5] * ct, x[:, 3], x[:, 5], x[:, 0], x[:, 1],
            sp * (0.5 + 0.5 * cp), st * (0.5 + 0.5 * ct)]


class NonlinearLaw(Controller):
    """``F = Σ pⱼ fⱼ(x)`` (module docstring); ``params`` (10,) for all runs or (N, 10) per run."""

    def __init__(self, params, name: str = "nonlinear") -> None:
        p = np.asarray(params, dtype=float)
        if p.shape[-1] != len(NAMES) or p.ndim not in (1, 2):
            raise ValueError(f"controller.params must have {len(NAMES)} values ({', '.join(NAMES)}), "
                             f"got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"controller.params must be finite, got {p.tolist()}")
        self.params = p
        self.name = name

    def __call__(self, x: np.ndarray) -> np.ndarray:
        f = terms(x)
        p = self.params
        # A fixed summation order (not BLAS): run i's force never depends on its batch.
        out = f[0] * p[..., 0]
        for j in range(1, len(NAMES)):
            out = out + f[j] * p[..., j]
        return out

    def __repr__(self) -> str:
        return f"NonlinearLaw({np.array2string(np.asarray(self.params), precision=4)})"


@dataclass
class NonlinearConf:
    name: str = "nonlinear"
    label: str | None = None
    params: dict[str, float] = field(default_factory=dict)  # one coefficient per term of NAMES


def build_nonlinear(conf: dict, sc) -> NonlinearLaw:
    params = dict(conf.get("params") or {})
    if set(params) != set(NAMES):
        missing, bad = sorted(set(NAMES) - set(params)), sorted(set(params) - set(NAMES))
        raise ControllerError(f"controller.params must give exactly {list(NAMES)}"
                              f"{f'; missing {missing}' if missing else ''}{f'; unknown {bad}' if bad else ''}")
    try:
        return NonlinearLaw([float(params[k]) for k in NAMES])
    except (TypeError, ValueError) as e:
        raise ControllerError(str(e)) from None


def shipped_params() -> dict[str, float]:
    """The coefficients of ``conf/controller/nonlinear.yaml`` (the shipped law: the fallback of the adaptive law
    and of the MPC)."""
    from omegaconf import OmegaConf

    from fipwc_cli.paths import conf_dir

    cfg = OmegaConf.to_container(OmegaConf.load(conf_dir() / "controller" / "nonlinear.yaml"))
    return {k: float(v) for k, v in cfg["params"].items()}


def handover_law(params: dict | None, key: str = "controller.handover_params") -> NonlinearLaw:
    """The nonlinear law a controller hands over to: ``params`` (one coefficient per term), or the shipped law
    for None; a one-line :class:`ControllerError` naming ``key`` otherwise."""
    hp = shipped_params() if params is None else params
    if not isinstance(hp, dict) or set(hp) != set(NAMES):
        raise ControllerError(f"{key} must give exactly {list(NAMES)} (or null for conf/controller/nonlinear.yaml), "
                              f"got {hp!r}")
    try:
        return NonlinearLaw([float(hp[k]) for k in NAMES])
    except (TypeError, ValueError) as e:
        raise ControllerError(f"{key}: {e}") from None
