"""Controllers: ``zero``, ``pd``, ``lqr``, ``nonlinear`` and ``policy`` (a trained actor), built from config.

Each kind accepts only its own keys (listed in ``KEYS``); anything else is an error
naming the key, so a typo never silently falls back to a default.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fipwc_cli.controllers.base import Controller, ControllerError, PredictorAdapter, saturate
from fipwc_cli.controllers.linear import LinearFeedback, PDGains, lqr, pd, zero

KEYS: dict[str, set[str]] = {
    "zero": {"name", "label"},
    "pd": {"name", "label", "gains"},
    "lqr": {"name", "label", "Q", "R", "discrete", "design"},
    "nonlinear": {"name", "label", "params"},
    "policy": {"name", "label", "path", "device"},
}

__all__ = ["KEYS", "Controller", "ControllerError", "LinearFeedback", "PDGains", "PredictorAdapter", "build",
           "saturate"]


def default_label(conf: dict[str, Any]) -> str:
    """The controller's name in results: its ``label``, else the kind, else (policies) the model's run folder."""
    if conf.get("label"):
        return str(conf["label"])
    if conf.get("name") == "policy":
        from fipwc_cli.controllers.policy import policy_label

        return policy_label(conf.get("path"))
    return str(conf.get("name"))


def build(conf: dict[str, Any], plant, sim, reward) -> Controller:
    """Build the controller described by ``conf`` (a plain dict of the ``controller`` node).

    ``plant`` is the nominal :class:`PlantParams` (LQR designs on it), ``sim`` the
    :class:`SimParams` (dt, F_max), ``reward`` the :class:`RewardSpec` (LQR's default Q, R).
    """
    name = conf.get("name")
    if name not in KEYS:
        raise ControllerError(f"unknown controller {name!r}; choose one of {sorted(KEYS)} "
                              f"(e.g. --controller pd or controller=lqr)")
    extra = set(conf) - KEYS[name]
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller {name!r}; "
                              f"allowed: {sorted(KEYS[name] - {'name'})}")
    label = conf.get("label") or default_label(conf)
    ctrl = _build(name, conf, plant, sim, reward)
    ctrl.name = str(label)
    return ctrl


def _build(name: str, conf: dict[str, Any], plant, sim, reward) -> Controller:
    if name == "zero":
        return zero()
    if name == "pd":
        gains = dict(conf.get("gains") or {})
        bad = set(gains) - set(PDGains.__dataclass_fields__)
        if bad:
            raise ControllerError(f"unknown PD gain(s) {sorted(bad)}; allowed: "
                                  f"{sorted(PDGains.__dataclass_fields__)}")
        try:
            return pd(PDGains(**{k: float(v) for k, v in gains.items()}))
        except (TypeError, ValueError) as e:
            raise ControllerError(str(e)) from None
    if name == "lqr":
        Qd = conf.get("Q")
        Q = np.diag(np.asarray(reward.weights if Qd is None else Qd, dtype=float))
        R = float(reward.force_weight if conf.get("R") is None else conf["R"])
        if Q.shape != (6, 6) or not np.all(np.isfinite(Q)) or np.any(np.diag(Q) < 0):
            raise ControllerError(f"controller.Q must be 6 non-negative finite numbers, got {Qd!r}")
        if not (np.isfinite(R) and R > 0):
            raise ControllerError(f"controller.R must be a positive number, got {conf.get('R')!r}")
        design = conf.get("design", "nominal")
        if design != "nominal":
            raise ControllerError(f"controller.design must be 'nominal', got {design!r}")
        return lqr(plant, sim.dt, Q, R, bool(conf.get("discrete", True)))
    if name == "nonlinear":
        from fipwc_cli.controllers.nonlinear import NAMES, NonlinearLaw

        params = dict(conf.get("params") or {})
        if set(params) != set(NAMES):
            missing, bad = sorted(set(NAMES) - set(params)), sorted(set(params) - set(NAMES))
            raise ControllerError(f"controller.params must give exactly {list(NAMES)}"
                                  f"{f'; missing {missing}' if missing else ''}{f'; unknown {bad}' if bad else ''}")
        try:
            return NonlinearLaw([float(params[k]) for k in NAMES])
        except (TypeError, ValueError) as e:
            raise ControllerError(str(e)) from None
    from fipwc_cli.controllers.policy import load_policy_controller

    return load_policy_controller(conf.get("path"), sim=sim, reward=reward, device=conf.get("device") or "cpu",
                                  plant=plant)
