r"""An adaptive controller that identifies each run's plant online (``controller=adaptive``).

Every other shipped law is memoryless. This one keeps, per run, an extended Kalman filter (EKF) over the five
uncertain parameters and the three OU disturbance samples, and redesigns a certainty-equivalence discrete LQR
on its current estimate at scheduled steps. Units are SI throughout (m, rad, s, N); the state is
``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards
+z; gains follow python-control's sign convention ``u = −K ξ``.

**Filter state** (per run, 8 numbers and an 8×8 covariance P):

    s = [η₁..η₅, y_ż, y_φ̇, y_θ̇],     θⱼ = mⱼ + σⱼ ηⱼ   for θ = (k1, k2, b1, b2, b3)

η is the parameter in prior-standard-deviation units; y the OU sample added after the previous step (m/s,
rad/s, rad/s).

**Prior.** The scenario draws θⱼ ~ |N(nⱼ, sⱼ²)| (``uncertainty``: sⱼ = 0.5 nⱼ by default). The filter starts
from the folded normal's own mean and standard deviation, mⱼ = E|N(nⱼ, sⱼ²)|, σⱼ = std|N(nⱼ, sⱼ²)|
(``prior_spread`` overrides sⱼ = prior_spread · nⱼ), i.e. η ~ N(0, 1); P₀ = blockdiag(I₅, 0₃), y₀ = the OU
initial value. After every update ηⱼ is projected onto θⱼ ≥ ``min_estimate`` · nⱼ (a folded normal is ≥ 0).

**Process model.** θ is constant (plus an optional random walk of ``param_walk`` prior stds per step on η);
y follows the OU discretisation the engine uses, ``y ← (a y + c + s ξ)·on``
(:meth:`~fipwc_cli.disturbances.OUDisturbance.coefficients`): prediction ŷ ← on·(a ŷ + c), P_yy ← a P_yy a + on s².

**Measurement model.** Calling the controller with x_{k+1} after it asked for u_k at x_k, the applied force is
F_k = clip(u_k, ±F_max) and

    x_{k+1} = RK4(x_k, F_k; θ) + E y_k,        E = the 6×3 selector of (ż, φ̇, θ̇)

with RK4 the project's own step (:func:`fipwc_cli.model.integrators.rk4_one`, the one copy of the physics).
The EKF linearises it in η by forward differences (step ``fd_step`` prior stds),
H = [∂RK4/∂η, E], innovation ν = x_{k+1} − RK4(x_k, F_k; θ̂) − E ŷ, measurement noise
R_m = diag(``meas_std``)² on (z, ż, φ, φ̇, θ, θ̇) (it stands for the linearisation error: the residual is
otherwise exact), gain K_f = P Hᵀ (H P Hᵀ + R_m)⁻¹, s ← s + K_f ν, P ← P − K_f H P. A run whose state is
frozen (diverged) or non-finite is not updated.

**Design.** At each step of ``schedule`` (strictly increasing step indices) every run's gain is redesigned on
its current θ̂ (certainty equivalence): A_d, B_d are the Jacobians of the RK4 step at x = 0, F = 0 (central
differences through ``rk4_one``, so the design model is the simulator's own discrete map). With
``feedforward`` the design state is ξ = [x_k, y_{k−1}] (the OU sample just inferred; the next one is
y_k = a y_{k−1} + noise and lands on the rates after step k):

    ξ_{k+1} = [[A_d, E·diag(a·on)], [0, diag(a·on)]] ξ_k + [B_d; 0] u_k

and the cost Σ x_kᵀ Q x_k + R u_k² (Q = diag(reward weights), R = reward force weight unless ``Q``/``R`` are
given). The discrete Riccati equation is solved per run by the structure-preserving doubling algorithm
(:func:`dare_sda`, tested against scipy). Then u = −K ξ̂ = −K_x x − K_y ŷ.

**Before the first redesign** (``before_design``): the nonlinear law (``nonlinear``) or the LQR designed on the
prior mean (``nominal_lqr``).

**Handover.** Wherever |φ| or |θ| > ``handover_angle`` [rad], the step's force is the nonlinear law's
(:class:`~fipwc_cli.controllers.nonlinear.NonlinearLaw` with ``handover_params``; null: the shipped
``conf/controller/nonlinear.yaml``). With ``drift_handover`` [m/s] set, a run whose estimated ż disturbance
|ŷ_ż| once exceeds it is handed to the nonlinear law for the rest of the episode (the cart drift has made
balancing hopeless; the nonlinear law lets the pendulum lie instead of chasing it).

Every operation is per run (numba loops over runs, small per-run matrices, fixed summation order), so run i
gives the same bits in any chunk size.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from fipwc_cli.controllers.base import Controller, saturate
from fipwc_cli.controllers.nonlinear import NonlinearLaw, handover_law
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import m_phi_of
from fipwc_cli.model.integrators import rk4_one
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.transition import saturate_scalar

NP = 5  # uncertain parameters
NY = 3  # OU channels
NS = NP + NY  # filter state
NX = 6  # plant state
NA = NX + NY  # design state with feed-forward

DEFAULTS: dict[str, Any] = {
    "name": "adaptive",
    "label": None,
    "Q": None,
    "R": None,
    "schedule": [5, 10, 20, 40, 80, 160, 320, 640],
    "before_design": "nonlinear",
    "handover_angle": 0.5,
    "drift_handover": 0.02,
    "feedforward": True,
    "prior_spread": None,
    "min_estimate": 1e-3,
    "param_walk": 0.0,
    "meas_std": [1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9],
    "fd_step": 1e-4,
    "iterations": 2,
    "riccati_tol": 1e-12,
    "riccati_max_iter": 80,
    "handover_params": None,
}
KEYS = frozenset(DEFAULTS)


@dataclass
class AdaptiveConf:
    """The ``controller=adaptive`` node's keys and types (a schema for the config registry); defaults as
    :data:`DEFAULTS` and ``conf/controller/adaptive.yaml``. Values are checked by :func:`build_adaptive`."""

    name: str = "adaptive"
    label: str | None = None
    Q: list[float] | None = None
    R: float | None = None
    schedule: list[int] = field(default_factory=lambda: list(DEFAULTS["schedule"]))
    before_design: str = "nonlinear"
    handover_angle: float = 0.5
    drift_handover: float | None = 0.02
    feedforward: bool = True
    prior_spread: float | None = None
    min_estimate: float = 1e-3
    param_walk: float = 0.0
    meas_std: list[float] = field(default_factory=lambda: list(DEFAULTS["meas_std"]))
    fd_step: float = 1e-4
    iterations: int = 2
    riccati_tol: float = 1e-12
    riccati_max_iter: int = 80
    handover_params: dict[str, float] | None = None
BEFORE = ("nonlinear", "nominal_lqr")


# --------------------------------------------------------------------------- small per-run linear algebra
@register_jitable
def _solve(W, Rhs, n, m):
    """Solve W X = Rhs in place (Gaussian elimination with partial pivoting); W (n, n), Rhs (n, m).
    Returns False if W is singular."""
    for c in range(n):
        piv = c
        best = abs(W[c, c])
        for r in range(c + 1, n):
            if abs(W[r, c]) > best:
                best = abs(W[r, c])
                piv = r
        if not best > 0.0:
            return False
        if piv != c:
            for j in range(n):
                W[c, j], W[piv, j] = W[piv, j], W[c, j]
            for j in range(m):
                Rhs[c, j], Rhs[piv, j] = Rhs[piv, j], Rhs[c, j]
        inv = 1.0 / W[c, c]
        for r in range(c + 1, n):
            f = W[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    W[r, j] -= f * W[c, j]
                for j in range(m):
                    Rhs[r, j] -= f * Rhs[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / W[c, c]
        for j in range(m):
            acc = Rhs[c, j]
            for k in range(c + 1, n):
                acc -= W[c, k] * Rhs[k, j]
            Rhs[c, j] = acc * inv
    return True


@register_jitable
def _matmul(A, B, C, n, k, m):
    """C[:n, :m] = A[:n, :k] @ B[:k, :m] (fixed order)."""
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for t in range(k):
                acc += A[i, t] * B[t, j]
            C[i, j] = acc


@register_jitable
def _dare_sda(A, B, Q, R, n, tol, max_iter, P):
    """Discrete algebraic Riccati equation P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q for one input, by the
    structure-preserving doubling algorithm (Chu, Fan, Lin 2005):

        A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q;  W = I + G H,
        A⁺ = A W⁻¹ A,  G⁺ = G + A W⁻¹ G Aᵀ,  H⁺ = H + Aᵀ H W⁻¹ A;   H → P.

    Writes P (n, n); returns the iteration count, or −1 if it failed (singular W, non-finite, no convergence).
    """
    Ak = A[:n, :n].copy()
    G = np.empty((n, n))
    H = Q[:n, :n].copy()
    for i in range(n):
        for j in range(n):
            G[i, j] = B[i] * B[j] / R
    W = np.empty((n, n))
    X = np.empty((n, 2 * n))  # [W⁻¹ A, W⁻¹ G]
    T = np.empty((n, n))
    An = np.empty((n, n))
    for it in range(max_iter):
        _matmul(G, H, W, n, n, n)
        for i in range(n):
            W[i, i] += 1.0
            for j in range(n):
                X[i, j] = Ak[i, j]
                X[i, n + j] = G[i, j]
        if not _solve(W, X, n, 2 * n):
            return -1
        # A⁺ = A (W⁻¹A)
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for t in range(n):
                    acc += Ak[i, t] * X[t, j]
                An[i, j] = acc
        # G⁺ = G + A (W⁻¹G) Aᵀ
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for t in range(n):
                    acc += Ak[i, t] * X[t, n + j]
                T[i, j] = acc
        for i in range(n):
            for j in range(i, n):
                acc = 0.0
                for t in range(n):
                    acc += T[i, t] * Ak[j, t]
                v = 0.5 * (G[i, j] + G[j, i]) + acc
                G[i, j] = v
                G[j, i] = v
        # H⁺ = H + Aᵀ H (W⁻¹A)
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for t in range(n):
                    acc += H[i, t] * X[t, j]
                T[i, j] = acc
        diff = 0.0
        norm = 0.0
        for i in range(n):
            for j in range(i, n):
                acc = 0.0
                for t in range(n):
                    acc += Ak[t, i] * T[t, j]
                acc2 = 0.0
                for t in range(n):
                    acc2 += Ak[t, j] * T[t, i]
                d = 0.5 * (acc + acc2)
                H[i, j] += d
                if j != i:
                    H[j, i] = H[i, j]
                diff = max(diff, abs(d))
                norm = max(norm, abs(H[i, j]))
        for i in range(n):
            for j in range(n):
                Ak[i, j] = An[i, j]
        if not (math.isfinite(diff) and math.isfinite(norm)):
            return -1
        if diff <= tol * norm:
            for i in range(n):
                for j in range(n):
                    P[i, j] = H[i, j]
            return it + 1
    return -1


@register_jitable
def _lqr_gain(A, B, Q, R, n, tol, max_iter, K):
    """K (n,) of u = −K ξ from the DARE solution: K = (R + BᵀPB)⁻¹ BᵀPA. Returns the SDA's count (−1: failed)."""
    P = np.empty((n, n))
    it = _dare_sda(A, B, Q, R, n, tol, max_iter, P)
    if it < 0:
        return it
    PB = np.empty(n)
    for i in range(n):
        acc = 0.0
        for t in range(n):
            acc += P[i, t] * B[t]
        PB[i] = acc
    den = R
    for i in range(n):
        den += B[i] * PB[i]
    for j in range(n):
        acc = 0.0
        for t in range(n):
            acc += PB[t] * A[t, j]
        K[j] = acc / den
    return it


@njit(cache=True)
def dare_sda(A, B, Q, R, tol=1e-12, max_iter=80):  # pragma: no cover - jit
    """Python entry to the per-run DARE solver (tests): returns ``(P, K, iterations)``; B is (n,), R a scalar."""
    n = A.shape[0]
    P = np.full((n, n), np.nan)
    it = _dare_sda(A, B, Q, R, n, tol, max_iter, P)
    K = np.full(n, np.nan)
    if it >= 0:
        _lqr_gain(A, B, Q, R, n, tol, max_iter, K)
    return P, K, it


# --------------------------------------------------------------------------- plant model in η coordinates
@register_jitable(inline="always")
def _rk4(x, F, th, pc):
    return rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4],
                   pc[0], pc[1], pc[2], pc[3], pc[4], pc[5], pc[6])


@register_jitable
def _discrete_model(th, pc, h, Ad, Bd):
    """Jacobians of the RK4 step at x = 0, F = 0 (central differences of step h): Ad (6, 6), Bd (6,)."""
    x = np.zeros(NX)
    for j in range(NX):
        x[j] = h
        p = _rk4(x, 0.0, th, pc)
        x[j] = -h
        m = _rk4(x, 0.0, th, pc)
        x[j] = 0.0
        for r in range(NX):
            Ad[r, j] = (p[r] - m[r]) / (2.0 * h)
    p = _rk4(x, h, th, pc)
    m = _rk4(x, -h, th, pc)
    for r in range(NX):
        Bd[r] = (p[r] - m[r]) / (2.0 * h)


@njit(cache=True)
def discrete_model(theta, pc, h=1e-6):  # pragma: no cover - jit
    """Python entry (tests): ``(Ad (6, 6), Bd (6,))`` of the RK4 step at x = 0, F = 0 for parameters theta (5,)."""
    Ad = np.empty((NX, NX))
    Bd = np.empty(NX)
    _discrete_model(theta, pc, h, Ad, Bd)
    return Ad, Bd


@register_jitable
def _design_one(th, pc, ya, Qd, R, ff, tol, max_iter, K):
    """Certainty-equivalence gain for parameters th: K (NA,) of u = −K [x, y] (zeros on y without ff)."""
    n = NA if ff else NX
    Ad = np.empty((NX, NX))
    Bd = np.empty(NX)
    _discrete_model(th, pc, 1e-6, Ad, Bd)
    A = np.zeros((n, n))
    B = np.zeros(n)
    Q = np.zeros((n, n))
    for i in range(NX):
        B[i] = Bd[i]
        Q[i, i] = Qd[i]
        for j in range(NX):
            A[i, j] = Ad[i, j]
    if ff:
        for c in range(NY):
            A[NX + c, NX + c] = ya[c]
            A[2 * c + 1, NX + c] = ya[c]  # the next sample a·y lands on the rate 2c+1 (ż, φ̇, θ̇)
    Kn = np.zeros(n)
    it = _lqr_gain(A, B, Q, R, n, tol, max_iter, Kn)
    if it < 0:
        return it
    for j in range(NA):
        K[j] = Kn[j] if j < n else 0.0
    return it


@njit(cache=True)
def design_gains(theta, pc, ya, Qd, R, ff, tol, max_iter):  # pragma: no cover - jit
    """Gains (N, 9) for parameter rows theta (N, 5) (tests and the nominal design)."""
    n = theta.shape[0]
    K = np.zeros((n, NA))
    its = np.zeros(n, dtype=np.int64)
    for i in range(n):
        its[i] = _design_one(theta[i], pc, ya, Qd, R, ff, tol, max_iter, K[i])
    return K, its


# --------------------------------------------------------------------------- the per-step kernel
@register_jitable
def _filter_one(i, x, xprev, Fprev, eta, yhat, P, mean, sd, lo_eta, ou, walk2, rm2, fd, iters, pc):
    """One EKF predict + update of run i with its new state x[i] (module docstring). A frozen (diverged) or
    non-finite run, or an update that is not finite, leaves the filter as it was."""
    frozen = True
    for r in range(NX):
        if not math.isfinite(x[i, r]):
            return
        if x[i, r] != xprev[i, r]:
            frozen = False
    if frozen:
        return
    # predict: θ constant (random walk walk2 on η), y ← on·(a y + c)
    s = np.empty(NS)
    Pp = np.empty((NS, NS))
    f = np.empty(NS)
    for a in range(NS):
        if a < NP:
            s[a] = eta[i, a]
            f[a] = 1.0
        else:
            c = a - NP
            s[a] = ou[3, c] * (ou[0, c] * yhat[i, c] + ou[1, c])
            f[a] = ou[3, c] * ou[0, c]
    for a in range(NS):
        for b in range(NS):
            Pp[a, b] = P[i, a, b] * (f[a] * f[b])
    for a in range(NP):
        Pp[a, a] += walk2
    for c in range(NY):
        Pp[NP + c, NP + c] += ou[3, c] * (ou[2, c] * ou[2, c])
    # measurement x⁺ = RK4(x, F; θ(η)) + E y, linearised at the current iterate sᵢ (iterated EKF: sᵢ₊₁ =
    # s̄ + K_f (x⁺ − h(sᵢ) − H (s̄ − sᵢ)), a Gauss-Newton step on the one-step residual; iters = 1 is the EKF)
    sbar = s.copy()
    th = np.empty(NP)
    xo = xprev[i]
    F = Fprev[i]
    H = np.zeros((NX, NS))
    for c in range(NY):
        H[2 * c + 1, NP + c] = 1.0
    nu = np.empty(NX)
    PHt = np.empty((NS, NX))
    S = np.empty((NX, NX))
    X = np.empty((NX, NS))
    for _ in range(iters):
        for j in range(NP):
            th[j] = mean[j] + sd[j] * s[j]
        base = _rk4(xo, F, th, pc)
        for j in range(NP):
            keep = th[j]
            th[j] = keep + sd[j] * fd
            pert = _rk4(xo, F, th, pc)
            th[j] = keep
            for r in range(NX):
                H[r, j] = (pert[r] - base[r]) / fd
        for r in range(NX):
            nu[r] = x[i, r] - base[r]
        for c in range(NY):
            nu[2 * c + 1] -= s[NP + c]
        for r in range(NX):  # + H (sᵢ − s̄)
            acc = 0.0
            for b in range(NS):
                acc += H[r, b] * (s[b] - sbar[b])
            nu[r] += acc
        # PHt = P̄ Hᵀ (8×6), S = H P̄ Hᵀ + R_m, X = S⁻¹ H P̄ (6×8), K_f = Xᵀ
        for a in range(NS):
            for r in range(NX):
                acc = 0.0
                for b in range(NS):
                    acc += Pp[a, b] * H[r, b]
                PHt[a, r] = acc
        for r in range(NX):
            for q in range(NX):
                acc = 0.0
                for b in range(NS):
                    acc += H[r, b] * PHt[b, q]
                S[r, q] = acc
        for r in range(NX):
            for q in range(r + 1, NX):
                v = 0.5 * (S[r, q] + S[q, r])
                S[r, q] = v
                S[q, r] = v
            S[r, r] += rm2[r]
        for r in range(NX):
            for a in range(NS):
                X[r, a] = PHt[a, r]
        if not _solve(S, X, NX, NS):
            return
        for a in range(NS):
            acc = 0.0
            for r in range(NX):
                acc += X[r, a] * nu[r]
            s[a] = sbar[a] + acc
        for j in range(NP):
            s[j] = max(s[j], lo_eta[j])
    for a in range(NS):
        for b in range(a, NS):
            acc = 0.0
            for r in range(NX):
                acc += PHt[a, r] * X[r, b]
            acc2 = 0.0
            for r in range(NX):
                acc2 += PHt[b, r] * X[r, a]
            v = 0.5 * ((Pp[a, b] - acc) + (Pp[b, a] - acc2))
            Pp[a, b] = v
            Pp[b, a] = v
    ok = True
    for a in range(NS):
        if not math.isfinite(s[a]) or not Pp[a, a] >= 0.0:
            ok = False
        for b in range(NS):
            if not math.isfinite(Pp[a, b]):
                ok = False
    if not ok:
        return
    for j in range(NP):
        eta[i, j] = max(s[j], lo_eta[j])  # θ ≥ min_estimate · nominal
    for c in range(NY):
        yhat[i, c] = s[NP + c]
    for a in range(NS):
        for b in range(NS):
            P[i, a, b] = Pp[a, b]


@register_jitable
def _run_step(i, x, unl, k, do_design, xprev, Fprev, eta, yhat, P, K, designed, latched, fails, mean, sd, lo_eta,
              ou, walk2, rm2, fd, iters, pc, ya, Qd, R, ff, tol, max_iter, ang, drift, fmax, bounded):
    if k > 0:
        _filter_one(i, x, xprev, Fprev, eta, yhat, P, mean, sd, lo_eta, ou, walk2, rm2, fd, iters, pc)
    if do_design:
        th = np.empty(NP)
        for j in range(NP):
            th[j] = mean[j] + sd[j] * eta[i, j]
        Kn = np.empty(NA)
        if _design_one(th, pc, ya, Qd, R, ff, tol, max_iter, Kn) >= 0:
            for j in range(NA):
                K[i, j] = Kn[j]
            designed[i] = True
        else:
            fails[i] += 1
    if drift > 0.0 and abs(yhat[i, 0]) > drift:
        latched[i] = True
    if designed[i] and not latched[i] and abs(x[i, 2]) <= ang and abs(x[i, 4]) <= ang:
        acc = 0.0
        for j in range(NX):
            acc += K[i, j] * x[i, j]
        for c in range(NY):
            acc += K[i, NX + c] * yhat[i, c]
        u = -acc
    else:
        u = unl[i]
    for j in range(NX):
        xprev[i, j] = x[i, j]
    Fprev[i] = saturate_scalar(u, fmax, bounded)
    return u


@njit(cache=True)
def _step_serial(x, unl, k, do_design, xprev, Fprev, eta, yhat, P, K, designed, latched, fails, mean, sd, lo_eta,
                 ou, walk2, rm2, fd, iters, pc, ya, Qd, R, ff, tol, max_iter, ang, drift, fmax, bounded, u):
    for i in range(x.shape[0]):  # pragma: no cover - jit
        u[i] = _run_step(i, x, unl, k, do_design, xprev, Fprev, eta, yhat, P, K, designed, latched, fails, mean, sd,
                         lo_eta, ou, walk2, rm2, fd, iters, pc, ya, Qd, R, ff, tol, max_iter, ang, drift, fmax, bounded)


@njit(cache=True, parallel=True)
def _step_parallel(x, unl, k, do_design, xprev, Fprev, eta, yhat, P, K, designed, latched, fails, mean, sd, lo_eta,
                   ou, walk2, rm2, fd, iters, pc, ya, Qd, R, ff, tol, max_iter, ang, drift, fmax, bounded, u):
    for i in prange(x.shape[0]):  # pragma: no cover - jit; runs are independent: same bits as serial
        u[i] = _run_step(i, x, unl, k, do_design, xprev, Fprev, eta, yhat, P, K, designed, latched, fails, mean, sd,
                         lo_eta, ou, walk2, rm2, fd, iters, pc, ya, Qd, R, ff, tol, max_iter, ang, drift, fmax, bounded)


PARALLEL_MIN_RUNS = 512
"""Chunks at least this large use numba's thread pool (when it has more than one thread); same bits."""


# --------------------------------------------------------------------------- the controller
class AdaptiveController(Controller):
    """EKF identification + scheduled certainty-equivalence LQR + nonlinear handover (module docstring).

    Per-run state lives in arrays of the chunk's size, allocated by :meth:`reset`. Set ``record = True``
    before a rollout to keep the estimates of every step in :attr:`history` (for figures).
    """

    identifies = True

    def __init__(self, *, mean, sd, nominal, lo_eta, pc, ou, Q, R, schedule, before, handover_angle, drift,
                 feedforward, walk, meas_std, fd_step, iterations, tol, max_iter, F_max, nonlinear: NonlinearLaw,
                 name: str = "adaptive") -> None:
        self.name = name
        self.mean, self.sd, self.nominal = (np.ascontiguousarray(v, dtype=np.float64) for v in (mean, sd, nominal))
        self.lo_eta = np.ascontiguousarray(lo_eta, dtype=np.float64)
        self.pc = np.ascontiguousarray(pc, dtype=np.float64)
        self.ou = np.ascontiguousarray(ou, dtype=np.float64)
        self.ya = np.ascontiguousarray(self.ou[0] * self.ou[3])
        self.Qd = np.ascontiguousarray(Q, dtype=np.float64)
        self.R = float(R)
        self.schedule = tuple(int(s) for s in schedule)
        self.before = before
        self.handover_angle = float(handover_angle)
        self.drift = -1.0 if drift is None else float(drift)
        self.feedforward = bool(feedforward)
        self.walk2 = float(walk) ** 2
        self.rm2 = np.ascontiguousarray(np.asarray(meas_std, dtype=np.float64) ** 2)
        self.fd_step = float(fd_step)
        self.iters = int(iterations)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self.bounded = F_max is not None
        self.fmax = float(F_max) if self.bounded else math.inf
        self.nonlinear = nonlinear
        K0, its = design_gains(self.mean[None, :], self.pc, self.ya, self.Qd, self.R, self.feedforward, self.tol,
                               self.max_iter)
        if its[0] < 0:
            raise ControllerError("the LQR on the prior mean has no stabilising Riccati solution; check "
                                  "controller.Q, controller.R and the plant")
        self.K_prior = K0[0]
        self.record = False
        self.history: dict[str, list[np.ndarray]] | None = None
        self.reset(1)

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

    ou_initial = np.zeros(NY)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n, NX):
            raise ValueError(f"adaptive controller was reset for {self.n} runs but got states of shape {x.shape}; "
                             "call reset(n) first")
        unl = np.ascontiguousarray(self.nonlinear(x), dtype=np.float64)
        u = np.empty(self.n)
        kern = _step_parallel if self.n >= PARALLEL_MIN_RUNS and numba.get_num_threads() > 1 else _step_serial
        kern(x, unl, self.k, self.k in self.schedule, self.xprev, self.Fprev, self.eta, self.yhat, self.P, self.K,
             self.designed, self.latched, self.fails, self.mean, self.sd, self.lo_eta, self.ou, self.walk2, self.rm2,
             self.fd_step, self.iters, self.pc, self.ya, self.Qd, self.R, self.feedforward, self.tol, self.max_iter,
             self.handover_angle, self.drift, self.fmax, self.bounded, u)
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
        self.Fprev[:] = saturate(u, self.fmax if self.bounded else None)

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
def folded_normal_moments(mu: float, s: float) -> tuple[float, float]:
    """Mean and standard deviation of |N(mu, s²)| (s > 0)."""
    r = mu / s
    mean = s * math.sqrt(2.0 / math.pi) * math.exp(-0.5 * r * r) + mu * math.erf(r / math.sqrt(2.0))
    var = mu * mu + s * s - mean * mean
    return mean, math.sqrt(max(var, 0.0))


def _number(conf: dict, key: str, *, positive: bool = False, nonneg: bool = False, allow_none: bool = False):
    v = conf[key]
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ControllerError(f"controller.{key} must be a finite number, got {v!r}; e.g. "
                              f"controller.{key}={DEFAULTS[key]}")
    if positive and not v > 0:
        raise ControllerError(f"controller.{key} must be positive, got {v!r}; e.g. controller.{key}={DEFAULTS[key]}")
    if nonneg and v < 0:
        raise ControllerError(f"controller.{key} must be non-negative, got {v!r}; "
                              f"e.g. controller.{key}={DEFAULTS[key]}")
    return float(v)


def build_adaptive(conf: dict[str, Any], sc) -> AdaptiveController:
    """Build the adaptive controller from the plain dict of the ``controller`` node and a
    :class:`~fipwc_cli.sim.batch.Scenario` (its nominal plant, disturbance, uncertainty, sim and reward).

    Missing keys take :data:`DEFAULTS` (the values of ``conf/controller/adaptive.yaml``); unknown keys and bad
    values raise :class:`ControllerError` with a one-line message naming the value and the fix.
    """
    conf = dict(conf)
    if conf.get("name", "adaptive") != "adaptive":
        raise ControllerError(f"build_adaptive needs controller.name 'adaptive', got {conf.get('name')!r}")
    extra = set(conf) - KEYS
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller 'adaptive'; "
                              f"allowed: {sorted(KEYS - {'name'})}")
    c = {**DEFAULTS, **conf}
    # schedule
    sched = c["schedule"]
    if (not isinstance(sched, list | tuple) or not sched
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in sched)):
        raise ControllerError(f"controller.schedule must be a non-empty list of step indices, got {sched!r}; "
                              f"e.g. controller.schedule={DEFAULTS['schedule']}")
    if sched[0] < 1 or any(b <= a for a, b in itertools.pairwise(sched)):
        raise ControllerError(f"controller.schedule must be strictly increasing step indices ≥ 1, got "
                              f"{list(sched)}; e.g. controller.schedule={DEFAULTS['schedule']}")
    if c["before_design"] not in BEFORE:
        raise ControllerError(f"controller.before_design must be one of {list(BEFORE)}, got {c['before_design']!r}")
    ang = _number(c, "handover_angle")
    if not ang > 0:
        raise ControllerError(f"controller.handover_angle must be a positive angle in rad, got {ang!r}; "
                              f"e.g. controller.handover_angle={DEFAULTS['handover_angle']}")
    drift = _number(c, "drift_handover", positive=True, allow_none=True)
    if not isinstance(c["feedforward"], bool):
        raise ControllerError(f"controller.feedforward must be true or false, got {c['feedforward']!r}")
    min_est = _number(c, "min_estimate", nonneg=True)
    walk = _number(c, "param_walk", nonneg=True)
    fd = _number(c, "fd_step", positive=True)
    tol = _number(c, "riccati_tol", positive=True)
    mi = c["riccati_max_iter"]
    if isinstance(mi, bool) or not isinstance(mi, int) or mi < 1:
        raise ControllerError(f"controller.riccati_max_iter must be a positive integer, got {mi!r}")
    iters = c["iterations"]
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 1:
        raise ControllerError(f"controller.iterations must be a positive integer (1: plain EKF), got {iters!r}")
    ms = c["meas_std"]
    if (not isinstance(ms, list | tuple) or len(ms) != NX
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                       for v in ms)):
        raise ControllerError(f"controller.meas_std must be 6 positive numbers (m, m/s, rad, rad/s, rad, rad/s), "
                              f"got {ms!r}")
    # cost
    Qd = c["Q"]
    Q = np.asarray(sc.reward.weights if Qd is None else Qd, dtype=float)
    if Q.shape != (NX,) or not np.all(np.isfinite(Q)) or np.any(Q < 0):
        raise ControllerError(f"controller.Q must be 6 non-negative finite numbers (the diagonal), got {Qd!r}")
    R = float(sc.reward.force_weight) if c["R"] is None else c["R"]
    if isinstance(R, bool) or not isinstance(R, int | float) or not (math.isfinite(R) and R > 0):
        raise ControllerError(f"controller.R must be a positive number, got {c['R']!r}")
    # prior
    spread = _number(c, "prior_spread", allow_none=True)
    if spread is not None and not spread > 0:
        raise ControllerError(f"controller.prior_spread must be positive (a fraction of each nominal), got "
                              f"{spread!r}; e.g. controller.prior_spread=0.5, or null for the scenario's")
    nominal = np.array([sc.plant.nominal_of(nm) for nm in UNCERTAIN])
    mean, sd = np.empty(NP), np.empty(NP)
    for j, nm in enumerate(UNCERTAIN):
        s = spread * nominal[j] if spread is not None else (
            sc.uncertainty.std(nominal[j]) if sc.uncertainty.enabled else 0.0)
        if not s > 0:
            raise ControllerError(f"the prior spread of {nm} is {s!r} (uncertainty disabled or zero nominal); "
                                  f"set controller.prior_spread to a positive fraction, e.g. 0.5")
        mean[j], sd[j] = folded_normal_moments(float(nominal[j]), float(s))
    lo_eta = (min_est * nominal - mean) / sd
    # handover law
    law = handover_law(c["handover_params"])
    p = sc.plant
    pc = np.array([p.m_t, p.m_b, p.m_c, p.L, p.g, m_phi_of(p), sc.sim.dt])
    ou = np.stack(sc.disturbance.coefficients(sc.sim.dt))
    ctrl = AdaptiveController(
        mean=mean, sd=sd, nominal=nominal, lo_eta=lo_eta, pc=pc, ou=ou, Q=Q, R=R, schedule=sched,
        before=c["before_design"], handover_angle=ang, drift=drift, feedforward=c["feedforward"], walk=walk,
        meas_std=ms, fd_step=fd, iterations=iters, tol=tol, max_iter=mi, F_max=sc.sim.F_max, nonlinear=law,
        name=str(c["label"] or "adaptive"))
    ctrl.ou_initial = sc.disturbance.initial(1)[0].copy()
    ctrl.reset(1)
    return ctrl
