"""Linear state-feedback laws: zero force, PD and LQR, all as ``u = −K x``.

Sign convention (as python-control's ``lqr``): ``u = −K x`` with
``x = [z, ż, φ, φ̇, θ, θ̇]`` and ``u`` the cart force [N], positive towards +z.
The PD law is written with gains ``G = −K`` so that its positive gains push the
cart *towards* the lean: ``F = kp_φ φ + kd_φ φ̇ + kp_θ θ + kd_θ θ̇ + kp_z z + kd_z ż``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.linearize import linearize
from fipwc_cli.model.params import PlantParams
from fipwc_cli.numerics import rowdot


class LinearFeedback(Controller):
    """``u = −K x`` for a gain row K (6,) [N per state unit], or one row per run (N, 6) (a population)."""

    def __init__(self, K: np.ndarray, name: str) -> None:
        K = np.asarray(K, dtype=float)
        K = K.reshape(6) if K.size == 6 else K.reshape(-1, 6)
        if not np.all(np.isfinite(K)):
            raise ValueError(f"controller gains must be finite, got {K.tolist()}")
        self.K = K
        self.name = name

    @property
    def kernel_gains(self) -> np.ndarray:
        """K for the batch engine's fused kernel, which computes the same ``−Σ_j x_j K_j`` in the same order."""
        return self.K

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return -rowdot(x, self.K)

    def __repr__(self) -> str:
        return f"LinearFeedback({self.name}, K={np.array2string(self.K, precision=4)})"


def zero() -> LinearFeedback:
    """F = 0: the open-loop plant (a reference row)."""
    return LinearFeedback(np.zeros(6), "zero")


@dataclass(frozen=True)
class PDGains:
    """PD gains, ``F = kp_φ φ + kd_φ φ̇ + kp_θ θ + kd_θ θ̇ + kp_z z + kd_z ż`` [N/rad, N·s/rad, N/m, N·s/m]."""

    kp_phi: float = 0.0
    kd_phi: float = 0.0
    kp_theta: float = 0.0
    kd_theta: float = 0.0
    kp_z: float = 0.0
    kd_z: float = 0.0

    def __post_init__(self) -> None:
        for k, v in self.__dict__.items():
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"controller.gains.{k} must be a finite number, got {v!r}")

    def as_K(self) -> np.ndarray:
        """K of ``u = −K x`` in state order."""
        return -np.array([self.kp_z, self.kd_z, self.kp_phi, self.kd_phi, self.kp_theta, self.kd_theta])


def pd(gains: PDGains) -> LinearFeedback:
    return LinearFeedback(gains.as_K(), "pd")


def lqr_gain(plant: PlantParams, dt: float, Q: np.ndarray, R: float, discrete: bool = True
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LQR gain for the linearisation of ``plant`` about x = 0.

    Discrete (default): minimises ``Σ_k x_kᵀ Q x_k + R u_k²`` on the zero-order-hold
    discretisation at ``dt`` (python-control ``c2d(..., 'zoh')`` + ``dlqr``), which
    matches the reward's per-step sum with the force held over the step.
    Continuous: ``∫ xᵀQx + R u² dt`` via ``lqr``. Returns ``(K, S, E)`` with
    ``u = −K x`` (K of shape (6,)), S the Riccati solution, E the closed-loop poles.
    """
    import control

    A, B = linearize(plant)
    try:
        if discrete:
            sysd = control.c2d(control.ss(A, B, np.eye(6), np.zeros((6, 1))), dt, method="zoh")
            K, S, E = control.dlqr(sysd.A, sysd.B, Q, R)
        else:
            K, S, E = control.lqr(A, B, Q, R)
    except (ValueError, np.linalg.LinAlgError) as e:  # scipy's Riccati solvers: an ill-posed or ill-scaled plant
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ValueError(f"the LQR design has no solution on this plant ({first}); check controller.Q, "
                         f"controller.R and the plant.* values") from None
    return np.asarray(K).reshape(6), np.asarray(S), np.asarray(E)


def lqr(plant: PlantParams, dt: float, Q: np.ndarray, R: float, discrete: bool = True) -> LinearFeedback:
    K, _, _ = lqr_gain(plant, dt, Q, R, discrete)
    return LinearFeedback(K, "lqr")


# -- config schemas (registered per option of the ``controller`` group) and builders ----------------------

@dataclass
class ZeroConf:
    name: str = "zero"
    label: str | None = None


@dataclass
class PDConf:
    name: str = "pd"
    label: str | None = None
    gains: dict[str, float] = field(default_factory=dict)  # PDGains fields [N/rad, N·s/rad, N/m, N·s/m]


@dataclass
class LQRConf:
    name: str = "lqr"
    label: str | None = None
    Q: list[float] | None = None  # diagonal of Q; null: the reward weights
    R: float | None = None  # null: the reward's force weight
    discrete: bool = True
    design: str = "nominal"


def build_zero(conf: dict, sc) -> LinearFeedback:
    return zero()


def build_pd(conf: dict, sc) -> LinearFeedback:
    gains = dict(conf.get("gains") or {})
    bad = set(gains) - set(PDGains.__dataclass_fields__)
    if bad:
        raise ControllerError(f"unknown PD gain(s) {sorted(bad)}; allowed: {sorted(PDGains.__dataclass_fields__)}")
    try:
        return pd(PDGains(**{k: float(v) for k, v in gains.items()}))
    except (TypeError, ValueError) as e:
        raise ControllerError(str(e)) from None


def build_lqr(conf: dict, sc) -> LinearFeedback:
    """The discrete LQR designed on the nominal plant, with Q = diag(reward weights), R = the force weight
    unless the config gives them."""
    Qd = conf.get("Q")
    Q = np.diag(np.asarray(sc.reward.weights if Qd is None else Qd, dtype=float))
    R = float(sc.reward.force_weight if conf.get("R") is None else conf["R"])
    if Q.shape != (6, 6) or not np.all(np.isfinite(Q)) or np.any(np.diag(Q) < 0):
        raise ControllerError(f"controller.Q must be 6 non-negative finite numbers, got {Qd!r}")
    if not (np.isfinite(R) and R > 0):
        raise ControllerError(f"controller.R must be a positive number, got {conf.get('R')!r}")
    design = conf.get("design", "nominal")
    if design != "nominal":
        raise ControllerError(f"controller.design must be 'nominal', got {design!r}")
    return lqr(sc.plant, sc.sim.dt, Q, R, bool(conf.get("discrete", True)))
