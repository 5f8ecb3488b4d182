r"""The adaptive controller's design: the discrete design model and a per-run doubling Riccati solver.

Units are SI (m, rad, s, N); the state is ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards
+z; gains follow python-control's sign convention ``u = −K ξ``.

**Design model.** For parameters θ = (k1, k2, b1, b2, b3), A_d, B_d are the Jacobians of the RK4 step at x = 0,
F = 0 (central differences of step h through :func:`~fipwc_cli.model.integrators.rk4_one`, so the design model
is the simulator's own discrete map, not a ZOH of the linearisation). With feed-forward the design state is
ξ = [x_k, y_{k−1}] (the OU sample just inferred; the next one is y_k = a y_{k−1} + noise and lands on the rates
after step k):

    ξ_{k+1} = [[A_d, E·diag(a·on)], [0, diag(a·on)]] ξ_k + [B_d; 0] u_k,   E = the 6×3 selector of (ż, φ̇, θ̇)

and the cost Σ ξ_kᵀ Q ξ_k + R u_k² with Q = blockdiag(diag(Q_x), 0₃) [Q_x on x in 1/m², s²/m², 1/rad², …;
R in 1/N²]. Without feed-forward ξ = x and the y-part of the gain is zero.

**Riccati equation** (one input): P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q, solved by the structure-preserving
doubling algorithm (Chu, Fan, Lin 2005):

    A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q;  W = I + G H,
    A⁺ = A W⁻¹ A,  G⁺ = G + A W⁻¹ G Aᵀ,  H⁺ = H + Aᵀ H W⁻¹ A;   H → P,

stopped when max |H⁺ − H| ≤ tol · max |H⁺|; then K = (R + BᵀPB)⁻¹ BᵀPA.

Every routine works on one run's small matrices in a fixed summation order (tested against scipy), so the
per-run loops of :mod:`fipwc_cli.controllers.adaptive_kernel` give the same bits in any chunk size.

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

from fipwc_cli.controllers.smallmat import matmul, solve
from fipwc_cli.model.integrators import rk4_one

NX = 6  # plant state
NY = 3  # OU channels (ż, φ̇, θ̇)
NA = NX + NY  # design state with feed-forward
FD_DESIGN = 1e-6  # central-difference step of the design model [m, m/s, rad, rad/s, N]


class DesignParams(NamedTuple):
    """The constants of a certainty-equivalence design (module docstring), as one numba argument."""

    pc: np.ndarray  # (7,) float64: m_t, m_b, m_c, L, g, m_φ [kg, m, m/s²], dt [s]
    ya: np.ndarray  # (3,) float64: a·on of each OU channel (the sample's one-step factor)
    Qd: np.ndarray  # (6,) float64: diagonal of Q_x
    R: float  # force weight [1/N²]
    ff: bool  # design on [x, y] (feed-forward of the inferred OU samples); False: on x only
    tol: float  # relative convergence tolerance of the doubling
    max_iter: int  # its iteration limit


# --------------------------------------------------------------------------- the design model
@register_jitable(inline="always")
def rk4_map(x, F, th, pc):
    """One RK4 step of the plant (6,) from state x (6,) with force F [N] and parameters th (5,) [SI]."""
    return rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4],
                   pc[0], pc[1], pc[2], pc[3], pc[4], pc[5], pc[6])


@register_jitable
def _discrete_model(th, pc, h, Ad, Bd):
    """Jacobians of the RK4 step at x = 0, F = 0 (central differences of step h): Ad (6, 6), Bd (6,)."""
    x = np.zeros(NX)
    for j in range(NX):
        x[j] = h
        p = rk4_map(x, 0.0, th, pc)
        x[j] = -h
        m = rk4_map(x, 0.0, th, pc)
        x[j] = 0.0
        for r in range(NX):
            Ad[r, j] = (p[r] - m[r]) / (2.0 * h)
    p = rk4_map(x, h, th, pc)
    m = rk4_map(x, -h, th, pc)
    for r in range(NX):
        Bd[r] = (p[r] - m[r]) / (2.0 * h)


@njit(cache=True)
def discrete_model(theta, pc, h=FD_DESIGN):  # pragma: no cover - jit
    """Python entry (tests): ``(Ad (6, 6), Bd (6,))`` of the RK4 step at x = 0, F = 0 for parameters theta (5,)."""
    Ad = np.empty((NX, NX))
    Bd = np.empty(NX)
    _discrete_model(theta, pc, h, Ad, Bd)
    return Ad, Bd


# --------------------------------------------------------------------------- the doubling algorithm
@register_jitable
def _sda_solve_w(Ak, G, H, W, X, n):
    """X = W⁻¹ [A, G] with W = I + G H (X (n, 2n)); False if W is singular."""
    matmul(G, H, W, n, n, n)
    for i in range(n):
        W[i, i] += 1.0
        for j in range(n):
            X[i, j] = Ak[i, j]
            X[i, n + j] = G[i, j]
    return solve(W, X, n, 2 * n)


@register_jitable
def _sda_update_ag(Ak, G, X, T, An, n):
    """An = A (W⁻¹A) and, in place, G ← G + A (W⁻¹G) Aᵀ (kept exactly symmetric); both from the old A."""
    matmul(Ak, X, An, n, n, n)  # X's first n columns: W⁻¹A
    matmul(Ak, X[:, n:], T, n, n, n)  # its last n (a view): W⁻¹G
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for t in range(n):
                acc += T[i, t] * Ak[j, t]
            v = 0.5 * (G[i, j] + G[j, i]) + acc
            G[i, j] = v
            G[j, i] = v


@register_jitable
def _sda_update_h(Ak, H, X, T, n):
    """In place H ← H + Aᵀ H (W⁻¹A) (symmetrised increment) from the old A; returns (max |ΔH|, max |H⁺|)."""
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
    return diff, norm


@register_jitable
def _dare_sda(A, B, Q, R, n, tol, max_iter, P):
    """The DARE of the module docstring for A (n, n), B (n,), Q (n, n), R > 0, by doubling.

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
        if not _sda_solve_w(Ak, G, H, W, X, n):
            return -1
        _sda_update_ag(Ak, G, X, T, An, n)
        diff, norm = _sda_update_h(Ak, H, X, T, n)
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
def sda_lqr_gain(A, B, Q, R, n, tol, max_iter, K):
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
        sda_lqr_gain(A, B, Q, R, n, tol, max_iter, K)
    return P, K, it


# --------------------------------------------------------------------------- certainty-equivalence design
@register_jitable
def design_one(th, dp, K):
    """Gain K (9,) of u = −K [x, y] for parameters th (5,) and the DesignParams dp (zeros on y without dp.ff).

    Returns the SDA's iteration count; on −1 (no stabilising solution) K is left as it was.
    """
    n = NA if dp.ff else NX
    Ad = np.empty((NX, NX))
    Bd = np.empty(NX)
    _discrete_model(th, dp.pc, FD_DESIGN, Ad, Bd)
    A = np.zeros((n, n))
    B = np.zeros(n)
    Q = np.zeros((n, n))
    for i in range(NX):
        B[i] = Bd[i]
        Q[i, i] = dp.Qd[i]
        for j in range(NX):
            A[i, j] = Ad[i, j]
    if dp.ff:
        for c in range(NY):
            A[NX + c, NX + c] = dp.ya[c]
            A[2 * c + 1, NX + c] = dp.ya[c]  # the next sample a·y lands on the rate 2c+1 (ż, φ̇, θ̇)
    Kn = np.zeros(n)
    it = sda_lqr_gain(A, B, Q, dp.R, n, dp.tol, dp.max_iter, Kn)
    if it < 0:
        return it
    for j in range(NA):
        K[j] = Kn[j] if j < n else 0.0
    return it


@njit(cache=True)
def design_gains(theta, dp):  # pragma: no cover - jit
    """Gains (N, 9) and SDA iteration counts (N,) for parameter rows theta (N, 5) (tests and the nominal design)."""
    n = theta.shape[0]
    K = np.zeros((n, NA))
    its = np.zeros(n, dtype=np.int64)
    for i in range(n):
        its[i] = design_one(theta[i], dp, K[i])
    return K, its
