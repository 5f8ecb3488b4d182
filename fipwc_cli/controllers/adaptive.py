r"""An adaptive controller that identifies each run's plant online (``controller=adaptive``).

Every other shipped law is memoryless. This one keeps, per run, an iterated extended Kalman filter over the five
uncertain parameters and the three OU disturbance samples (:mod:`fipwc_cli.controllers.ekf`, with its equations)
and redesigns a certainty-equivalence discrete LQR on its current estimate at scheduled steps
(:mod:`fipwc_cli.controllers.riccati`). Units are SI throughout (m, rad, s, N); the state is
``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z; gains follow python-control's sign
convention ``u = −K ξ``.

**Prior.** The scenario draws θⱼ ~ |N(nⱼ, sⱼ²)| for θ = (k1, k2, b1, b2, b3) (``uncertainty``: sⱼ = 0.5 nⱼ by
default). The filter starts from the folded normal's own mean and standard deviation, mⱼ = E|N(nⱼ, sⱼ²)|,
σⱼ = std|N(nⱼ, sⱼ²)| (``prior_spread`` overrides sⱼ = prior_spread · nⱼ), i.e. η = (θ − m)/σ ~ N(0, 1);
P₀ = blockdiag(I₅, 0₃), ŷ₀ = the OU initial value; η is kept ≥ (``min_estimate`` · n − m)/σ.

**Law.** At each step of ``schedule`` (strictly increasing step indices) every run's gain is redesigned on its
current θ̂ = m + σ η̂ (certainty equivalence; with ``feedforward`` on ξ = [x, ŷ]); a failed design keeps the
previous gain and is counted. Then u = −K ξ̂ = −K_x x − K_y ŷ. Before the first redesign (``before_design``):
the nonlinear law (``nonlinear``) or the LQR designed on the prior mean (``nominal_lqr``).

**Handover.** Wherever |φ| or |θ| > ``handover_angle`` [rad], the step's force is the nonlinear law's
(:class:`~fipwc_cli.controllers.nonlinear.NonlinearLaw` with ``handover_params``; null: the shipped
``conf/controller/nonlinear.yaml``). With ``drift_handover`` [m/s] set, a run whose estimated ż disturbance
|ŷ_ż| once exceeds it is handed to the nonlinear law for the rest of the episode (the cart drift has made
balancing hopeless; the nonlinear law lets the pendulum lie instead of chasing it).

The filter sees the force really applied, F_k = clip(u_k, ±F_max) (:func:`fipwc_cli.transition.saturate_scalar`;
:meth:`AdaptiveController.applied` when a caller adds to u). Every operation is per run (numba loops over runs,
small per-run matrices, fixed summation order), so run i gives the same bits in any chunk size, serial or parallel.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.ekf import NP, NS, FilterParams, FilterState, filter_step
from fipwc_cli.controllers.nonlinear import NonlinearLaw, handover_law
from fipwc_cli.controllers.riccati import NA, NX, NY, DesignParams, design_gains, design_one
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.threads import use_thread_pool
from fipwc_cli.transition import saturate, saturate_scalar
from fipwc_cli.validators import choice, integer, number


@dataclass
class AdaptiveConf:
    """The ``controller=adaptive`` node's keys, types and defaults (a schema for the config registry; the same
    values as ``conf/controller/adaptive.yaml``, tested). Values are checked by :func:`build_adaptive`."""

    name: str = "adaptive"
    label: str | None = None
    Q: list[float] | None = None
    R: float | None = None
    schedule: list[int] = field(default_factory=lambda: [5, 10, 20, 40, 80, 160, 320, 640])
    before_design: str = "nonlinear"
    handover_angle: float = 0.5
    drift_handover: float | None = 0.02
    feedforward: bool = True
    prior_spread: float | None = None
    min_estimate: float = 1e-3
    param_walk: float = 0.0
    meas_std: list[float] = field(default_factory=lambda: [1e-9] * 6)
    fd_step: float = 1e-4
    iterations: int = 2
    riccati_tol: float = 1e-12
    riccati_max_iter: int = 80
    handover_params: dict[str, float] | None = None


KEYS = frozenset(f.name for f in dataclasses.fields(AdaptiveConf))
BEFORE = ("nonlinear", "nominal_lqr")


# --------------------------------------------------------------------------- the per-step kernel
class LawParams(NamedTuple):
    """The law's own constants, as one numba argument (the kernel also takes a FilterParams and a DesignParams:
    flat tuples, since numba's parallel loops cannot take a tuple nested in a tuple)."""

    ang: float  # handover angle [rad]
    drift: float  # drift handover threshold on |ŷ_ż| [m/s]; ≤ 0: never
    fmax: float  # force limit [N] (inf without one)
    bounded: bool  # whether the force is saturated at fmax


class LawState(NamedTuple):
    """The law's per-run state, rows = runs (the controller's arrays, updated in place)."""

    K: np.ndarray  # (N, 9): gain on [x, ŷ]
    designed: np.ndarray  # (N,) bool: K is in use (a redesign succeeded, or before_design = nominal_lqr)
    latched: np.ndarray  # (N,) bool: handed to the nonlinear law for good (drift)
    fails: np.ndarray  # (N,) int64: failed redesigns


@register_jitable  # not inline="always": numba 0.68's prange loses writes to a NamedTuple's arrays in its body
def _run_step(i, x, unl, k, do_design, fs, ls, fp, dp, lp):
    """Run i's force at step k (module docstring): filter, redesign if scheduled, the law or the handover.

    It writes the filter's and the law's state through ``fs`` and ``ls`` (NamedTuples of arrays). That is safe in
    :func:`_step_parallel` only because this function is called, not inlined: numba 0.68's parallel loops silently
    drop writes like ``st.a[i] = v`` made in the loop's own body (inlined code included), while a call, a local
    alias ``a = st.a`` or a plain tuple keeps them (fipwc_cli/kernel.py passes plain tuples for that reason)."""
    if k > 0:
        filter_step(i, x, fs, fp)
    if do_design:
        th = np.empty(NP)
        for j in range(NP):
            th[j] = fp.mean[j] + fp.sd[j] * fs.eta[i, j]
        Kn = np.empty(NA)
        if design_one(th, dp, Kn) >= 0:
            for j in range(NA):
                ls.K[i, j] = Kn[j]
            ls.designed[i] = True
        else:
            ls.fails[i] += 1
    if lp.drift > 0.0 and abs(fs.yhat[i, 0]) > lp.drift:
        ls.latched[i] = True
    if ls.designed[i] and not ls.latched[i] and abs(x[i, 2]) <= lp.ang and abs(x[i, 4]) <= lp.ang:
        acc = 0.0
        for j in range(NX):
            acc += ls.K[i, j] * x[i, j]
        for c in range(NY):
            acc += ls.K[i, NX + c] * fs.yhat[i, c]
        u = -acc
    else:
        u = unl[i]
    for j in range(NX):
        fs.xprev[i, j] = x[i, j]
    fs.Fprev[i] = saturate_scalar(u, lp.fmax, lp.bounded)
    return u


@njit(cache=True)
def _step_serial(x, unl, k, do_design, fs, ls, fp, dp, lp, u):
    for i in range(x.shape[0]):  # pragma: no cover - jit
        u[i] = _run_step(i, x, unl, k, do_design, fs, ls, fp, dp, lp)


@njit(cache=True, parallel=True)
def _step_parallel(x, unl, k, do_design, fs, ls, fp, dp, lp, u):
    for i in prange(x.shape[0]):  # pragma: no cover - jit; runs are independent: same bits as serial
        u[i] = _run_step(i, x, unl, k, do_design, fs, ls, fp, dp, lp)


# --------------------------------------------------------------------------- the controller
class AdaptiveController(Controller):
    """EKF identification + scheduled certainty-equivalence LQR + nonlinear handover (module docstring).

    Per-run state lives in arrays of the chunk's size, allocated by :meth:`reset`. Set ``record = True``
    before a rollout to keep the estimates of every step in :attr:`history` (for figures).
    """

    identifies = True

    def __init__(self, *, filt: FilterParams, design: DesignParams, nominal, schedule, before: str,
                 handover_angle: float, drift: float | None, F_max: float | None, nonlinear: NonlinearLaw,
                 ou_initial, name: str = "adaptive") -> None:
        self.name = name
        self.nominal = np.ascontiguousarray(nominal, dtype=np.float64)
        self.schedule = tuple(int(s) for s in schedule)
        self.before = before
        self.handover_angle = float(handover_angle)
        self.feedforward = bool(design.ff)
        self.F_max = None if F_max is None else float(F_max)
        self.filter_params, self.design_params = filt, design
        self.law_params = LawParams(self.handover_angle, -1.0 if drift is None else float(drift),
                                    math.inf if F_max is None else float(F_max), F_max is not None)
        self.nonlinear = nonlinear
        self.ou_initial = np.ascontiguousarray(ou_initial, dtype=np.float64)
        K0, its = design_gains(filt.mean[None, :], design)
        if its[0] < 0:
            raise ControllerError("the LQR on the prior mean has no stabilising Riccati solution; check "
                                  "controller.Q, controller.R and the plant")
        self.K_prior = K0[0]
        self.record = False
        self.history: dict[str, list[np.ndarray]] | None = None
        self.reset(1)

    @property
    def mean(self) -> np.ndarray:
        """Prior mean m (5,) of (k1, k2, b1, b2, b3) [SI]."""
        return self.filter_params.mean

    @property
    def sd(self) -> np.ndarray:
        """Prior standard deviation σ (5,) [SI]: θ = m + σ η."""
        return self.filter_params.sd

    def reset(self, n: int) -> None:
        """Fresh per-run state for a chunk of n runs: prior estimates, the OU initial values, no gain yet."""
        self.n = n
        self.k = 0
        self.eta = np.zeros((n, NP))
        self.yhat = np.ascontiguousarray(np.broadcast_to(self.ou_initial, (n, NY)).copy())
        self.P = np.zeros((n, NS, NS))
        for j in range(NP):
            self.P[:, j, j] = 1.0
        self.xprev = np.zeros((n, NX))
        self.Fprev = np.zeros(n)
        self.K = np.ascontiguousarray(np.broadcast_to(self.K_prior, (n, NA)).copy())
        self.designed = np.full(n, self.before == "nominal_lqr", dtype=np.bool_)
        self.latched = np.zeros(n, dtype=np.bool_)
        self.fails = np.zeros(n, dtype=np.int64)
        self.history = {"theta": [], "std": [], "yhat": []} if self.record else None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n, NX):
            raise ValueError(f"adaptive controller was reset for {self.n} runs but got states of shape {x.shape}; "
                             "call reset(n) first")
        unl = np.ascontiguousarray(self.nonlinear(x), dtype=np.float64)
        u = np.empty(self.n)
        kern = _step_parallel if use_thread_pool(self.n, per_step=True) else _step_serial
        kern(x, unl, self.k, self.k in self.schedule, FilterState(self.xprev, self.Fprev, self.eta, self.yhat, self.P),
             LawState(self.K, self.designed, self.latched, self.fails), self.filter_params, self.design_params,
             self.law_params, u)
        self.k += 1
        if self.history is not None:
            est = self.estimates()
            self.history["theta"].append(np.stack([est[nm][0] for nm in UNCERTAIN], -1))
            self.history["std"].append(np.stack([est[nm][1] for nm in UNCERTAIN], -1))
            self.history["yhat"].append(self.yhat.copy())
        return u

    def applied(self, u: np.ndarray) -> None:
        """Record the force the engine will really apply this step when it is not this law's own (a residual
        policy or an MPC adds to it): ``u`` (N,) requested [N], saturated as the engine saturates it. Without this
        the filter's next one-step residual would blame the difference on the plant and the disturbances."""
        u = np.asarray(u, dtype=np.float64).reshape(self.n)
        self.Fprev[:] = saturate(u, self.F_max)

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The filter's current estimate of each uncertain parameter: name → (mean (N,), std (N,)) in SI units."""
        out = {}
        for j, nm in enumerate(UNCERTAIN):
            out[nm] = (self.mean[j] + self.sd[j] * self.eta[:, j],
                       self.sd[j] * np.sqrt(np.maximum(self.P[:, j, j], 0.0)))
        return out

    def __repr__(self) -> str:
        return (f"AdaptiveController(schedule={list(self.schedule)}, handover_angle={self.handover_angle}, "
                f"feedforward={self.feedforward}, before={self.before!r})")


# --------------------------------------------------------------------------- the builder
def _default(key: str) -> Any:
    """The :class:`AdaptiveConf` default of ``key`` (the example of its error messages)."""
    f = next(f for f in dataclasses.fields(AdaptiveConf) if f.name == key)
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _f64(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64)


def folded_normal_moments(mu: float, s: float) -> tuple[float, float]:
    """Mean and standard deviation of |N(mu, s²)| (s > 0)."""
    r = mu / s
    mean = s * math.sqrt(2.0 / math.pi) * math.exp(-0.5 * r * r) + mu * math.erf(r / math.sqrt(2.0))
    var = mu * mu + s * s - mean * mean
    return mean, math.sqrt(max(var, 0.0))


def _vector(v: Any, key: str, what: str, example: list[float], **sign) -> list[float]:
    """``v`` as 6 finite numbers (``sign``: positive=True or nonneg=True), else one line naming the whole list."""
    bad = ControllerError(f"controller.{key} must be {what}, got {v!r}; e.g. controller.{key}={example}")
    if not isinstance(v, list | tuple) or len(v) != NX:
        raise bad
    try:
        return [number(e, key, example=example, **sign) for e in v]
    except ControllerError:
        raise bad from None


def _schedule(v: Any) -> list[int]:
    eg = f"e.g. controller.schedule={_default('schedule')}"
    if (not isinstance(v, list | tuple) or not v
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in v)):
        raise ControllerError(f"controller.schedule must be a non-empty list of step indices, got {v!r}; {eg}")
    if v[0] < 1 or any(b <= a for a, b in itertools.pairwise(v)):
        raise ControllerError(f"controller.schedule must be strictly increasing step indices ≥ 1, got {list(v)}; {eg}")
    return list(v)


def _checked(conf: dict[str, Any]) -> dict[str, Any]:
    """The node with the :class:`AdaptiveConf` defaults for missing keys, every value checked and converted."""
    if conf.get("name", "adaptive") != "adaptive":
        raise ControllerError(f"build_adaptive needs controller.name 'adaptive', got {conf.get('name')!r}")
    extra = set(conf) - KEYS
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller 'adaptive'; "
                              f"allowed: {sorted(KEYS - {'name'})}")
    c = {**dataclasses.asdict(AdaptiveConf()), **conf}
    c["schedule"] = _schedule(c["schedule"])
    choice(c["before_design"], "before_design", BEFORE)
    if not isinstance(c["feedforward"], bool):  # choice() would let 0 and 1 pass (1 == True)
        raise ControllerError(f"controller.feedforward must be true or false, got {c['feedforward']!r}")
    for key in ("handover_angle", "fd_step", "riccati_tol"):
        c[key] = number(c[key], key, positive=True, example=_default(key))
    for key in ("min_estimate", "param_walk"):
        c[key] = number(c[key], key, nonneg=True, example=_default(key))
    c["drift_handover"] = number(c["drift_handover"], "drift_handover", positive=True, allow_none=True,
                                 example=f"{_default('drift_handover')} (null: never)")
    c["prior_spread"] = number(c["prior_spread"], "prior_spread", positive=True, allow_none=True,
                               example="0.5 (a fraction of each nominal; null: the scenario's)")
    c["R"] = number(c["R"], "R", positive=True, allow_none=True, example="0.1 (null: the reward's force weight)")
    for key, unit in (("riccati_max_iter", ""), ("iterations", "1: plain EKF")):
        c[key] = integer(c[key], key, unit=unit, example=_default(key))
    c["meas_std"] = _vector(c["meas_std"], "meas_std", "6 positive numbers (m, m/s, rad, rad/s, rad, rad/s)",
                            _default("meas_std"), positive=True)
    if c["Q"] is not None:
        c["Q"] = _vector(c["Q"], "Q", "6 non-negative finite numbers (the diagonal)", [0.1, 0.5, 1.0, 1.0, 1.2, 1.0],
                         nonneg=True)
    return c


def _prior(spread: float | None, min_est: float, sc) -> tuple[np.ndarray, ...]:
    """The prior (module docstring): nominal n, mean m, std σ and the lower bound of η, each (5,)."""
    nominal = np.array([sc.plant.nominal_of(nm) for nm in UNCERTAIN])
    mean, sd = np.empty(NP), np.empty(NP)
    for j, nm in enumerate(UNCERTAIN):
        s = spread * nominal[j] if spread is not None else (
            sc.uncertainty.std(nominal[j]) if sc.uncertainty.enabled else 0.0)
        if not s > 0:
            raise ControllerError(f"the prior spread of {nm} is {s!r} (uncertainty disabled or zero nominal); "
                                  f"set controller.prior_spread to a positive fraction, e.g. 0.5")
        mean[j], sd[j] = folded_normal_moments(float(nominal[j]), float(s))
    return nominal, mean, sd, (min_est * nominal - mean) / sd


def build_adaptive(conf: dict[str, Any], sc) -> AdaptiveController:
    """Build the adaptive controller from the plain dict of the ``controller`` node and a
    :class:`~fipwc_cli.sim.batch.Scenario` (its nominal plant, disturbance, uncertainty, sim and reward).

    Missing keys take the :class:`AdaptiveConf` defaults (the values of ``conf/controller/adaptive.yaml``);
    unknown keys and bad values raise :class:`ControllerError` with a one-line message naming the value and the fix.
    """
    c = _checked(dict(conf))
    Q = np.asarray(sc.reward.weights if c["Q"] is None else c["Q"], dtype=float)
    R = float(sc.reward.force_weight) if c["R"] is None else c["R"]
    nominal, mean, sd, lo_eta = _prior(c["prior_spread"], c["min_estimate"], sc)
    law = handover_law(c["handover_params"])
    p = sc.plant
    pc = plant_constants(p, sc.sim.dt)
    ou = _f64(np.stack(sc.disturbance.coefficients(sc.sim.dt)))
    filt = FilterParams(_f64(mean), _f64(sd), _f64(lo_eta), ou, c["param_walk"] ** 2,
                        _f64(np.asarray(c["meas_std"], dtype=np.float64) ** 2), c["fd_step"], c["iterations"], pc)
    design = DesignParams(pc, _f64(ou[0] * ou[3]), _f64(Q), R, c["feedforward"], c["riccati_tol"],
                          c["riccati_max_iter"])
    return AdaptiveController(filt=filt, design=design, nominal=nominal, schedule=c["schedule"],
                              before=c["before_design"], handover_angle=c["handover_angle"],
                              drift=c["drift_handover"], F_max=sc.sim.F_max, nonlinear=law,
                              ou_initial=sc.disturbance.initial(1)[0].copy(), name=str(c["label"] or "adaptive"))
