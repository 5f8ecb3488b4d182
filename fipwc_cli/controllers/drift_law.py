r"""The nonlinear law with an online drift observer, redesigned for the d_ż drift (``controller=drift_law``).

State ``x = [z, ż, φ, φ̇, θ, θ̇]`` (m, m/s, rad, rad/s, rad, rad/s), angles from the upward vertical, positive towards
+z; ``F`` the cart force [N], positive towards +z; SI units throughout. The engine saturates the requested force.

**Drift observer (identifies the cart's damping online; no other plant knowledge).** The horizontal momentum

    p(x) = (m_c + m_b + m_t) ż + (m_b + m_t) l cos φ · φ̇ + m_t L cos θ · θ̇                       [kg·m/s]

obeys ``ṗ = F − β ż − (b₁ + b₂) l φ̇ cos φ − b₁ L θ̇ cos θ`` with β = b₁ + b₂ + b₃ (the z row of M(q) q̈ = Q, see
:mod:`fipwc_cli.model.dynamics`): it involves only the known masses and lengths and the damping, not the springs.
Over one step the positions do not jump (the OU samples are added to the rates), so, neglecting the link damping
(b₁, b₂ ~ 10⁻³ N·s/m) and the angular channels' tiny share,

    r_k = p(x_{k+1}) − p(x_k) − F_k dt = −β (z_{k+1} − z_k) + M y_k + v_k,        M = m_c + m_b + m_t

where ``y_k`` [m/s] is the ż sample added after step k and ``F_k`` the force really applied. A two-state Kalman
filter per run over ``(β, y)`` (β constant, prior mean and std from the scenario's nominal b₁ + b₂ + b₃ and its
uncertainty; y a random walk with the scenario's per-step OU std ``s_ż``; residual std ``meas_std`` [kg·m/s])
gives ``ŷ`` and ``β̂`` after every step. The identity holds to ~10⁻⁶ kg·m/s on the engine's RK4 step.

**Drift weight.** With the filter's std σ_y of ŷ and the evidence ``e_k = |ŷ_k| − n_σ σ_y,k`` [m/s]
(``drift_sigmas`` = n_σ), ``w_k = clip((max_{j≤k} e_j − drift_dead) / (drift_full − drift_dead), 0, 1)`` (latched:
once the drift has been seen, the run stays in drift mode). The filter's errors are consistent with σ_y (normalised
rms 0.9 with d_ż, 0.7 without on 300 runs of seed 1004), so without d_ż e stays below ``drift_dead`` and w = 0,
while with it w reaches 1 within a few steps.

**Law.** With the coasting reference ``z_r`` (``z_r ← z_r + dt · w · c_z · ŷ``, from 0) and ``x_e = x`` but
``z_e = z − z_r``, ``ż_e = ż − w · c_v · ŷ``:

    F = Σⱼ (pⱼ + w · (rⱼ + qⱼ · Gⱼ(x))) fⱼ(x_e) + w · a · ŷ
        + w · (h_φ d_φ s̄_φ + h_θ d_θ s̄_θ) + w · c_β · β̂ · ż_e                                              [N]

where ``fⱼ`` and ``pⱼ`` are the nonlinear law's ten terms and coefficients (:mod:`fipwc_cli.controllers.nonlinear`;
``base_params``, null: ``conf/controller/nonlinear.yaml``), ``qⱼ`` the ``corrections`` and ``rⱼ`` the
``drift_corrections`` (same names and units as pⱼ: rⱼ acts in drift mode at any posture, qⱼ only as a link falls), and
the gates are d_φ = (1 − cos φ)/2 for the φ terms (sin_phi, phidot_cos_phi, phidot, sin_phi_up),
d_θ = (1 − cos θ)/2 for the θ terms and D = 1 − (1 − d_φ)(1 − d_θ) for z, ż: 0 upright, 1 hanging. ``c_v``
(``coast_velocity``, dimensionless) lets the cart coast at ż ≈ c_v ŷ instead of holding it against the drift,
``c_z`` (``coast_position``, dimensionless) moves the position reference with it, and ``a`` (``drift_feedforward``,
N·s/m) feeds the drift forward. ``s̄_φ``, ``s̄_θ`` are exponential moving averages of sin φ, sin θ
(``s̄ ← s̄ + (1 − e^{−λ dt})(sin − s̄)``, λ = ``rest_rate`` [1/s], from 0): with ``h_φ = −p_sin_phi`` a hanging link's
sin φ term acts on its swing about the (drift-tilted) rest instead of on its rest angle (``rest_phi``, ``rest_theta``
[N]). ``c_β`` (``friction_comp``, dimensionless) compensates that share of the identified damping β̂ on ż_e: the
friction-dominated cart (M/β ≈ 18 ms) turns force into velocity, and cancelling part of β gives the force more
authority over the cart's acceleration, which is what torques the links. With w = 0 (no drift seen; or all 26 tuned
coefficients zero) the force is the nonlinear law's, to the bit (the moving averages run but their terms carry w).

Every operation is per run and elementwise (no reduction across runs), so run i gives the same bits in any chunk.
Every row may carry its own tuned coefficients (``tuned`` of shape (N, 26)), so a CMA-ES population runs as one
batch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.nonlinear import NAMES, handover_law, terms
from fipwc_cli.errors import ControllerError
from fipwc_cli.transition import saturate
from fipwc_cli.validators import number

# The gate of each of the nonlinear law's terms (NAMES order): 0 d_φ, 1 d_θ, 2 D (either link down).
GATES = (0, 0, 1, 1, 0, 1, 2, 2, 0, 1)
SCALARS = ("coast_velocity", "coast_position", "drift_feedforward", "rest_phi", "rest_theta", "friction_comp")
TUNED = (*(f"corrections.{k}" for k in NAMES), *(f"drift_corrections.{k}" for k in NAMES), *SCALARS)
"""The 26 tuned coefficients, in the order of a ``tuned`` row: q (ten gated corrections), r (ten ungated ones), then
c_v, c_z, a, h_φ, h_θ, c_β."""


@dataclass
class DriftLawConf:
    """The ``controller=drift_law`` node's keys, types and defaults (the schema; values checked by :func:`build`)."""

    name: str = "drift_law"
    label: str | None = None
    base_params: dict[str, float] | None = None  # the nonlinear law's coefficients; null: the shipped ones
    corrections: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in NAMES})
    drift_corrections: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in NAMES})
    coast_velocity: float = 0.0     # c_v, dimensionless
    coast_position: float = 0.0     # c_z, dimensionless
    drift_feedforward: float = 0.0  # a [N·s/m]
    rest_phi: float = 0.0           # h_φ [N]
    rest_theta: float = 0.0         # h_θ [N]
    friction_comp: float = 0.0      # c_β, dimensionless
    rest_rate: float = 1.0          # λ [1/s]
    drift_sigmas: float = 3.0       # n_σ, dimensionless
    drift_dead: float = 0.002       # m/s
    drift_full: float = 0.01        # m/s
    meas_std: float = 1.0e-4        # kg·m/s: the momentum residual's std in the filter


KEYS = frozenset(f.name for f in dataclasses.fields(DriftLawConf))


@dataclass(frozen=True)
class Observer:
    """Constants of the momentum observer: masses [kg] and lengths [m], the prior of β [N·s/m], the per-step
    variance of the drift's random walk [(m/s)²] and of the residual [(kg·m/s)²], the step dt [s], y's prior."""

    m_t: float
    m_b: float
    m_c: float
    L: float
    beta_mean: float
    beta_var: float
    q_y: float
    r: float
    dt: float
    y0: float

    def momentum(self, x: np.ndarray) -> np.ndarray:
        """p(x) [kg·m/s] for states (N, 6) (module docstring)."""
        m_link = (self.m_b + self.m_t) * 0.5 * self.L
        return ((self.m_c + self.m_b + self.m_t) * x[:, 1] + m_link * np.cos(x[:, 2]) * x[:, 3]
                + self.m_t * self.L * np.cos(x[:, 4]) * x[:, 5])


def observer_for(sc, meas_std: float) -> Observer:
    """The observer's constants from scenario ``sc``: its nominal masses, β's prior from its uncertainty (mean
    b₁+b₂+b₃ at nominal, variance the sum of the three draws' variances) and the ż channel's per-step OU std."""
    p, unc = sc.plant, sc.uncertainty
    var = sum(unc.std(p.nominal_of(n)) ** 2 for n in ("b1", "b2", "b3")) if unc.enabled else 0.0
    _, _, s, _ = sc.disturbance.coefficients(sc.sim.dt)  # the ż channel's model, on or off; κ dt ~ 1e-4 neglected
    return Observer(m_t=float(p.m_t), m_b=float(p.m_b), m_c=float(p.m_c), L=float(p.L),
                    beta_mean=float(p.nominal_of("b1") + p.nominal_of("b2") + p.nominal_of("b3")),
                    beta_var=max(float(var), 1e-12), q_y=float(s[0] ** 2),
                    r=float(meas_std) ** 2, dt=float(sc.sim.dt), y0=float(sc.disturbance.initial(1)[0, 0]))


class DriftLaw(Controller):
    """``F = Σ (pⱼ + w (rⱼ + qⱼ Gⱼ)) fⱼ(x_e) + w a ŷ`` with the momentum observer's ŷ (module docstring).

    ``tuned`` is (26,) for every run or (N, 26) per run, in :data:`TUNED` order.
    """

    def __init__(self, base, tuned, obs: Observer, F_max: float | None, drift_dead: float, drift_full: float,
                 drift_sigmas: float = 3.0, rest_rate: float = 1.0, name: str = "drift_law") -> None:
        t = np.asarray(tuned, dtype=float)
        if t.shape[-1] != len(TUNED) or t.ndim not in (1, 2) or not np.all(np.isfinite(t)):
            raise ValueError(f"tuned coefficients must be {len(TUNED)} finite values ({', '.join(TUNED)}), "
                             f"got shape {t.shape}")
        self.base = np.asarray(base.params, dtype=float)
        self.q, self.r = t[..., :10], t[..., 10:20]
        self.cv, self.cz, self.a, self.h_phi, self.h_th, self.cb = (t[..., 20 + i] for i in range(6))
        self.obs, self.F_max, self.name = obs, F_max, name
        self.dead, self.full, self.sigmas = float(drift_dead), float(drift_full), float(drift_sigmas)
        self.rest_gain = -np.expm1(-float(rest_rate) * obs.dt)  # the EMA's per-step gain 1 − exp(−λ dt)
        self.reset(0)

    def reset(self, n: int) -> None:
        """Fresh observer (β̂ = prior mean, ŷ = y₀, P = diag(prior var, 0)), weight 0 and coasting reference 0."""
        o = self.obs
        self.beta = np.full(n, o.beta_mean)
        self.y = np.full(n, o.y0)
        self.P = np.zeros((n, 3))  # P_ββ, P_βy, P_yy
        self.P[:, 0] = o.beta_var
        self.ymax = np.zeros(n)
        self.zr = np.zeros(n)
        self.rest = np.zeros((n, 2))  # EMAs of sin φ, sin θ
        self.prev_x: np.ndarray | None = None
        self.Fprev = np.zeros(n)

    def _observe(self, x: np.ndarray) -> None:
        """One Kalman step on ``r = −β Δz + M y`` with the last applied force (module docstring)."""
        o, P = self.obs, self.P
        P[:, 2] += o.q_y  # y is a random walk: predict
        h0 = -(x[:, 0] - self.prev_x[:, 0])
        h1 = o.m_c + o.m_b + o.m_t
        r = o.momentum(x) - o.momentum(self.prev_x) - self.Fprev * o.dt
        ph0 = P[:, 0] * h0 + P[:, 1] * h1  # (P hᵀ)_β
        ph1 = P[:, 1] * h0 + P[:, 2] * h1  # (P hᵀ)_y
        s = h0 * ph0 + h1 * ph1 + o.r
        k0, k1 = ph0 / s, ph1 / s
        innov = r - (h0 * self.beta + h1 * self.y)
        self.beta = self.beta + k0 * innov
        self.y = self.y + k1 * innov
        P[:, 0] -= k0 * ph0
        P[:, 1] -= k0 * ph1
        P[:, 2] -= k1 * ph1

    def weight(self) -> np.ndarray:
        """The drift weight w (N,) in [0, 1] from the largest evidence |ŷ| − n_σ σ_y so far (module docstring)."""
        self.ymax = np.maximum(self.ymax, np.abs(self.y) - self.sigmas * np.sqrt(np.maximum(self.P[:, 2], 0.0)))
        return np.clip((self.ymax - self.dead) / (self.full - self.dead), 0.0, 1.0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.prev_x is not None:
            self._observe(x)
        w = self.weight()
        wy = w * self.y
        self.zr = self.zr + self.obs.dt * self.cz * wy
        xe = x.copy()
        xe[:, 0] = x[:, 0] - self.zr
        xe[:, 1] = x[:, 1] - self.cv * wy
        f = terms(xe)
        self.rest += self.rest_gain * (np.stack([f[0], f[2]], axis=1) - self.rest)
        dphi, dth = 0.5 - 0.5 * np.cos(x[:, 2]), 0.5 - 0.5 * np.cos(x[:, 4])
        gates = (w * dphi, w * dth, w * (1.0 - (1.0 - dphi) * (1.0 - dth)))
        q, r, p = self.q, self.r, self.base
        # A fixed summation order (the nonlinear law's), so w = 0 gives its force to the bit.
        out = f[0] * (p[0] + (w * r[..., 0] + q[..., 0] * gates[0]))
        for j in range(1, len(NAMES)):
            out = out + f[j] * (p[j] + (w * r[..., j] + q[..., j] * gates[GATES[j]]))
        u = out + (self.a * wy + (gates[0] * self.h_phi * self.rest[:, 0] + gates[1] * self.h_th * self.rest[:, 1])
                   + w * self.cb * self.beta * xe[:, 1])
        self.prev_x = x.copy()
        self.Fprev = saturate(u, self.F_max)
        return u

    def applied(self, u: np.ndarray) -> None:
        """The observer uses the force really requested by a caller (saturated as the engine does)."""
        self.Fprev = saturate(np.asarray(u, dtype=float), self.F_max)

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """β̂ = b₁ + b₂ + b₃ [N·s/m] and ŷ_ż [m/s] with their filter stds."""
        return {"b1+b2+b3": (self.beta.copy(), np.sqrt(np.maximum(self.P[:, 0], 0.0))),
                "y_zdot": (self.y.copy(), np.sqrt(np.maximum(self.P[:, 2], 0.0)))}


def _coefficients(d: Any, key: str) -> dict[str, float]:
    """``d`` as exactly the ten named coefficients, finite floats; a one-line error naming ``key`` otherwise."""
    if not isinstance(d, dict) or set(d) != set(NAMES):
        have = set(d) if isinstance(d, dict) else set()
        missing, bad = sorted(set(NAMES) - have), sorted(have - set(NAMES))
        raise ControllerError(f"controller.{key} must give exactly {list(NAMES)}, got {d!r}"
                              f"{f'; missing {missing}' if missing else ''}{f'; unknown {bad}' if bad else ''}")
    return {k: number(d[k], f"{key}.{k}", example=0.0) for k in NAMES}


def checked(conf: dict[str, Any]) -> dict[str, Any]:
    """The node with the :class:`DriftLawConf` defaults for missing keys, every value checked (one-line errors)."""
    extra = set(conf) - KEYS
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller 'drift_law'; "
                              f"allowed: {sorted(KEYS - {'name'})}")
    c = {**dataclasses.asdict(DriftLawConf()), **conf}
    c["corrections"] = _coefficients(c["corrections"], "corrections")
    c["drift_corrections"] = _coefficients(c["drift_corrections"], "drift_corrections")
    for key, ex in (("coast_velocity", 0.5), ("coast_position", 1.0), ("drift_feedforward", -10.0),
                    ("rest_phi", -100.0), ("rest_theta", -40.0), ("friction_comp", 0.5)):
        c[key] = number(c[key], key, example=ex)
    for key, ex in (("drift_dead", 0.002), ("drift_full", 0.01), ("meas_std", 1e-4)):
        c[key] = number(c[key], key, positive=True, example=ex)
    c["drift_sigmas"] = number(c["drift_sigmas"], "drift_sigmas", nonneg=True, example=3.0)
    c["rest_rate"] = number(c["rest_rate"], "rest_rate", positive=True, example=1.0)
    if not c["drift_full"] > c["drift_dead"]:
        raise ControllerError(f"controller.drift_full must exceed controller.drift_dead, got {c['drift_full']!r} "
                              f"≤ {c['drift_dead']!r}; e.g. controller.drift_full=0.01")
    return c


def tuned_row(c: dict[str, Any]) -> np.ndarray:
    """The 26 tuned coefficients of a checked node, in :data:`TUNED` order."""
    return np.array([c["corrections"][k] for k in NAMES] + [c["drift_corrections"][k] for k in NAMES]
                    + [c[k] for k in SCALARS], dtype=float)


def build(conf: dict[str, Any], sc, tuned: np.ndarray | None = None) -> DriftLaw:
    """Build the law from the plain dict of the ``controller`` node and scenario ``sc``; ``tuned`` (N, 26)
    overrides the node's coefficients per run (a tuner's population)."""
    c = checked(conf)
    base = handover_law(c["base_params"], key="controller.base_params")
    return DriftLaw(base, tuned_row(c) if tuned is None else tuned, observer_for(sc, c["meas_std"]), sc.sim.F_max,
                    c["drift_dead"], c["drift_full"], c["drift_sigmas"], c["rest_rate"],
                    name=str(c["label"] or "drift_law"))
