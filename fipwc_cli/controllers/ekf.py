r"""The adaptive controller's identification filter: one iterated-EKF step per run and control step.

Units are SI throughout (m, rad, s, N); the plant state is ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force
[N], positive towards +z.

**Filter state** (per run, 8 numbers and an 8×8 covariance P):

    s = [η₁..η₅, y_ż, y_φ̇, y_θ̇],     θⱼ = mⱼ + σⱼ ηⱼ   for θ = (k1, k2, b1, b2, b3)

η is the parameter in prior-standard-deviation units (m, σ: the prior's mean and std, see
:mod:`fipwc_cli.controllers.adaptive`); y the OU sample added after the previous step (m/s, rad/s, rad/s).

**Process model.** θ is constant (plus an optional random walk of variance ``walk2`` [prior std²] per step on
η); y follows the OU discretisation the engine uses, ``y ← (a y + c + s ξ)·on`` with ξ ~ N(0, 1)
(:meth:`~fipwc_cli.disturbances.OUDisturbance.coefficients`, rows a, c, s, on per channel). Prediction:

    η̄ = η,  ŷ̄ = on·(a ŷ + c);   P̄ = F P F + Q_p,  F = diag(1₅, on·a),  Q_p = diag(walk2·1₅, on·s²)

(on ∈ {0, 1}, so on² = on; the noise enters P̄ as the variance s², not the std s).

**Measurement model.** Called with x_{k+1} after the law asked for u_k at x_k, the applied force is
F_k = clip(u_k, ±F_max) and

    x_{k+1} = RK4(x_k, F_k; θ) + E y_k,        E = the 6×3 selector of (ż, φ̇, θ̇)

with RK4 the project's own step (:func:`fipwc_cli.model.integrators.rk4_one`, the one copy of the physics).

**Update** (iterated EKF, ``iters`` Gauss-Newton steps on the one-step residual; 1 is the plain EKF). At iterate
sᵢ (s₀ = s̄) the model is linearised in η by forward differences (step ``fd`` prior stds),
H = [∂RK4/∂η, E]; innovation ν = x_{k+1} − RK4(x_k, F_k; θ(sᵢ)) − E ŷᵢ + H (sᵢ − s̄); measurement noise
R_m = diag(rm2) on (z, ż, φ, φ̇, θ, θ̇) (it stands for the linearisation error: the residual is otherwise exact);
gain K_f = P̄ Hᵀ (H P̄ Hᵀ + R_m)⁻¹, sᵢ₊₁ = s̄ + K_f ν, each ηⱼ projected onto ηⱼ ≥ lo_etaⱼ
(θⱼ ≥ ``min_estimate`` · nominalⱼ: a folded normal is ≥ 0). Finally P = P̄ − K_f H P̄ (symmetrised) with the last
iterate's H. A run whose state is frozen (diverged) or non-finite is not updated, nor is one whose update is
not finite.

numba's ``cache=True`` keys a cached kernel on its own file only: the kernels of
:mod:`fipwc_cli.controllers.adaptive` compile this module's code into theirs, so after editing it clear their
cache (``fipwc_cli/controllers/__pycache__/adaptive.*.nbi``/``.nbc``) or touch ``adaptive.py``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fipwc_cli.controllers.riccati import NX, NY, rk4_map
from fipwc_cli.controllers.smallmat import matmul, solve

NP = 5  # uncertain parameters
NS = NP + NY  # filter state


class FilterParams(NamedTuple):
    """The filter's constants (module docstring), as one numba argument."""

    mean: np.ndarray  # (5,) float64: prior mean m of θ [SI]
    sd: np.ndarray  # (5,) float64: prior std σ of θ [SI]
    lo_eta: np.ndarray  # (5,) float64: lower bound of η (θ ≥ min_estimate · nominal)
    ou: np.ndarray  # (4, 3) float64: OU rows a, c, s, on per channel (ż, φ̇, θ̇)
    walk2: float  # random-walk variance of η per step [prior std²]
    rm2: np.ndarray  # (6,) float64: measurement-noise variances R_m [m², m²/s², rad², …]
    fd: float  # forward-difference step of ∂RK4/∂η [prior stds]
    iters: int  # Gauss-Newton iterations of the update (1: plain EKF)
    pc: np.ndarray  # (7,) float64: m_t, m_b, m_c, L, g, m_φ [kg, m, m/s²], dt [s]


class FilterState(NamedTuple):
    """The filter's per-run state, rows = runs (the controller's arrays, updated in place)."""

    xprev: np.ndarray  # (N, 6): the state x_k the last force was asked at
    Fprev: np.ndarray  # (N,): the force F_k applied at it [N]
    eta: np.ndarray  # (N, 5): η
    yhat: np.ndarray  # (N, 3): ŷ [m/s, rad/s, rad/s]
    P: np.ndarray  # (N, 8, 8): covariance of s


# The steps of filter_step are inlined into it (numba IR): it then compiles as the one function it was before
# the split, its buffers local to it; as separate calls the adaptive kernel was about 8% slower.
@register_jitable(inline="always")
def _updatable(i, x, xprev):
    """Whether run i's new state x[i] is finite and moved (a diverged run is frozen: its state repeats)."""
    frozen = True
    for r in range(NX):
        if not math.isfinite(x[i, r]):
            return False
        if x[i, r] != xprev[i, r]:
            frozen = False
    return not frozen


@register_jitable(inline="always")
def _predict(eta_i, yhat_i, P_i, fp, s, Pp):
    """Prediction of one run (module docstring): s̄ into s (8,), P̄ into Pp (8, 8)."""
    ou = fp.ou
    f = np.empty(NS)  # the diagonal of F
    for a in range(NS):
        if a < NP:
            s[a] = eta_i[a]
            f[a] = 1.0
        else:
            c = a - NP
            s[a] = ou[3, c] * (ou[0, c] * yhat_i[c] + ou[1, c])
            f[a] = ou[3, c] * ou[0, c]
    for a in range(NS):
        for b in range(NS):
            Pp[a, b] = P_i[a, b] * (f[a] * f[b])
    for a in range(NP):
        Pp[a, a] += fp.walk2
    for c in range(NY):
        Pp[NP + c, NP + c] += ou[3, c] * (ou[2, c] * ou[2, c])  # on · s²: the OU noise's variance


@njit(cache=True)
def predict(eta, yhat, P, fp):  # pragma: no cover - jit
    """Python entry (tests): the prediction ``(s̄ (8,), P̄ (8, 8))`` of one run from η (5,), ŷ (3,), P (8, 8)."""
    s = np.empty(NS)
    Pp = np.empty((NS, NS))
    _predict(eta, yhat, P, fp, s, Pp)
    return s, Pp


@register_jitable(inline="always")
def _linearise(x_i, xo, F, s, sbar, fp, th, H, nu):
    """At iterate s: H's η-columns (forward differences) and the innovation ν = x⁺ − h(s) + H (s − s̄)."""
    for j in range(NP):
        th[j] = fp.mean[j] + fp.sd[j] * s[j]
    base = rk4_map(xo, F, th, fp.pc)
    for j in range(NP):
        keep = th[j]
        th[j] = keep + fp.sd[j] * fp.fd
        pert = rk4_map(xo, F, th, fp.pc)
        th[j] = keep
        for r in range(NX):
            H[r, j] = (pert[r] - base[r]) / fp.fd
    for r in range(NX):
        nu[r] = x_i[r] - base[r]
    for c in range(NY):
        nu[2 * c + 1] -= s[NP + c]
    for r in range(NX):
        acc = 0.0
        for b in range(NS):
            acc += H[r, b] * (s[b] - sbar[b])
        nu[r] += acc


@register_jitable(inline="always")
def _gain(Pp, H, rm2, PHt, S, X):
    """PHt = P̄ Hᵀ (8, 6), S = H P̄ Hᵀ + R_m (6, 6), X = S⁻¹ H P̄ (6, 8) = K_fᵀ. False if S is singular."""
    matmul(Pp, H.T, PHt, NS, NS, NX)  # a view: the same products summed in the same order
    matmul(H, PHt, S, NX, NS, NX)
    for r in range(NX):
        for q in range(r + 1, NX):
            v = 0.5 * (S[r, q] + S[q, r])
            S[r, q] = v
            S[q, r] = v
        S[r, r] += rm2[r]
    for r in range(NX):
        for a in range(NS):
            X[r, a] = PHt[a, r]
    return solve(S, X, NX, NS)


@register_jitable(inline="always")
def _posterior(Pp, PHt, X):
    """In place P̄ ← P̄ − K_f H P̄, the two triangles averaged (exactly symmetric)."""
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


@register_jitable(inline="always")
def _commit(i, s, Pp, fs, lo_eta):
    """Store run i's update in fs, unless it is not finite or a variance is negative."""
    for a in range(NS):
        if not math.isfinite(s[a]) or not Pp[a, a] >= 0.0:
            return
        for b in range(NS):
            if not math.isfinite(Pp[a, b]):
                return
    for j in range(NP):
        fs.eta[i, j] = max(s[j], lo_eta[j])  # θ ≥ min_estimate · nominal
    for c in range(NY):
        fs.yhat[i, c] = s[NP + c]
    for a in range(NS):
        for b in range(NS):
            fs.P[i, a, b] = Pp[a, b]


@register_jitable
def filter_step(i, x, fs, fp):
    """One predict + update of run i (module docstring) with its new state x[i] (N, 6), the FilterState fs
    and the FilterParams fp. A frozen or non-finite run, or an update that is not finite, leaves fs as it was."""
    if not _updatable(i, x, fs.xprev):
        return
    s = np.empty(NS)
    Pp = np.empty((NS, NS))
    _predict(fs.eta[i], fs.yhat[i], fs.P[i], fp, s, Pp)
    sbar = s.copy()
    th = np.empty(NP)
    H = np.zeros((NX, NS))
    for c in range(NY):
        H[2 * c + 1, NP + c] = 1.0  # E: the OU sample lands on the rates
    nu = np.empty(NX)
    PHt = np.empty((NS, NX))
    S = np.empty((NX, NX))
    X = np.empty((NX, NS))
    for _ in range(fp.iters):
        _linearise(x[i], fs.xprev[i], fs.Fprev[i], s, sbar, fp, th, H, nu)
        if not _gain(Pp, H, fp.rm2, PHt, S, X):
            return
        for a in range(NS):  # sᵢ₊₁ = s̄ + K_f ν
            acc = 0.0
            for r in range(NX):
                acc += X[r, a] * nu[r]
            s[a] = sbar[a] + acc
        for j in range(NP):
            s[j] = max(s[j], fp.lo_eta[j])
    _posterior(Pp, PHt, X)
    _commit(i, s, Pp, fs, fp.lo_eta)
