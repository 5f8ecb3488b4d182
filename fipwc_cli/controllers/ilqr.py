r"""iLQR on the engine's own step, one run at a time (the kernels of :mod:`fipwc_cli.controllers.ce_planner`).

State ``x = [z, ż, φ, φ̇, θ, θ̇]`` (m, m/s, rad, rad/s, rad, rad/s), force ``F`` [N] (positive towards +z),
``th = (k1, k2, b1, b2, b3)`` [N/m, N/m, N·s/m ×3], ``pc`` the plant constants of
:func:`fipwc_cli.model.dynamics.plant_constants` (``[m_t, m_b, m_c, L, g, m_φ, dt]``).

**Model.** ``x_{k+1} = RK4(x_k, F_k; th) + y`` with ``y = (0, y_ż, 0, y_φ̇, 0, y_θ̇)`` held over the horizon: the
engine's step (:func:`fipwc_cli.transition.step_scalar`) with the disturbance samples replaced by a constant (the
certainty-equivalent forecast).

**Cost.** ``J = Σ_k dt (Σ_i w_i x_{k+1,i}² + f_w F_k²)``: the negated reward of the engine (post-disturbance states,
raw angles), |F_k| ≤ F_max.

**Iteration** (Gauss-Newton iLQR): the step's Jacobians A_k, B_k by central differences (h = 1e-6); the backward
pass with g = 2 dt w ∘ x_{k+1} + V_x, H = diag(2 dt w) + V_xx,
``Q_x = A_kᵀ g, Q_u = B_kᵀ g + 2 dt f_w F_k, Q_xx = A_kᵀ H A_k, Q_uu = B_kᵀ H B_k + 2 dt f_w, Q_ux = B_kᵀ H A_k``,
``δF = k_k + K_k δx`` with ``k_k = −Q_u/(Q_uu + μ)``, ``K_k = −Q_ux/(Q_uu + μ)`` (a step whose F_k + k_k leaves the
box is clamped to it and gets K_k = 0); the forward pass ``F = clip(F̄_k + α k_k + K_k (x − x̄_k))`` on the model
for α ∈ :data:`ALPHAS`, the first that lowers J accepted. No α accepted: μ × 100 and the backward pass again
(at most 6 times, from μ = 1e-6; an accepted step divides μ by 10).

Every loop has a fixed order and no BLAS call, so a run's plan is the same bits in any batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fipwc_cli.model.integrators import rk4_one

ALPHAS = np.array([1.0, 0.5, 0.25, 0.1, 0.03])
"""The line search's step lengths, in the order tried."""


@njit(cache=True)
def model_step(x, F, th, pc, y, out):  # pragma: no cover - jit
    """The engine's step with the disturbance held: RK4 with F held, then y (3,) added to ż, φ̇, θ̇."""
    r = rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4],
                pc[0], pc[1], pc[2], pc[3], pc[4], pc[5], pc[6])
    for i in range(6):
        out[i] = r[i]
    out[1] += y[0]
    out[3] += y[1]
    out[5] += y[2]


@njit(cache=True)
def stage_cost(xn, F, w, fw, dt):  # pragma: no cover - jit
    """dt (Σ w_i xn_i² + f_w F²): the negated reward of one step."""
    c = w[0] * xn[0] * xn[0]
    for i in range(1, 6):
        c += w[i] * xn[i] * xn[i]
    return dt * (c + fw * F * F)


@njit(cache=True)
def plan_cost(U, X, w, fw, dt):  # pragma: no cover - jit
    """J of a plan: forces U (H,), states X (H+1, 6) from its first state."""
    J = 0.0
    for k in range(U.shape[0]):
        J += stage_cost(X[k + 1], U[k], w, fw, dt)
    return J


@njit(cache=True)
def law_rollout(x0, law, th, pc, y, Fmax, U, X):  # pragma: no cover - jit
    """The nonlinear law (coefficients ``law`` (10,), :mod:`fipwc_cli.controllers.nonlinear`) on the model from x0:
    fills U (H,) and X (H+1, 6)."""
    X[0] = x0
    for k in range(U.shape[0]):
        x = X[k]
        sp, cp, st, ct = np.sin(x[2]), np.cos(x[2]), np.sin(x[4]), np.cos(x[4])
        u = (law[0] * sp + law[1] * x[3] * cp + law[2] * st + law[3] * x[5] * ct + law[4] * x[3] + law[5] * x[5]
             + law[6] * x[0] + law[7] * x[1] + law[8] * sp * (0.5 + 0.5 * cp) + law[9] * st * (0.5 + 0.5 * ct))
        U[k] = min(max(u, -Fmax), Fmax)
        model_step(x, U[k], th, pc, y, X[k + 1])


@njit(cache=True)
def track(x0, U, X, K, th, pc, y, Fmax):  # pragma: no cover - jit
    """The plan (U, X, K) re-rolled from x0 with its own gains, in place (a re-plan's warm start)."""
    xn = np.empty(6)
    xc = x0.copy()
    for k in range(U.shape[0]):
        u = U[k]
        for i in range(6):
            u += K[k, i] * (xc[i] - X[k, i])
        U[k] = min(max(u, -Fmax), Fmax)
        X[k] = xc
        model_step(xc, U[k], th, pc, y, xn)
        xc[:] = xn
    X[U.shape[0]] = xc


@njit(cache=True)
def jacobians(U, X, th, pc, y, A, B):  # pragma: no cover - jit
    """The model step's Jacobians along the plan by central differences (h = 1e-6): A (H, 6, 6), B (H, 6)."""
    h = 1e-6
    xa, xb, xt = np.empty(6), np.empty(6), np.empty(6)
    for k in range(U.shape[0]):
        for j in range(6):
            for i in range(6):
                xt[i] = X[k, i]
            xt[j] += h
            model_step(xt, U[k], th, pc, y, xa)
            xt[j] -= 2.0 * h
            model_step(xt, U[k], th, pc, y, xb)
            for i in range(6):
                A[k, i, j] = (xa[i] - xb[i]) / (2.0 * h)
        model_step(X[k], U[k] + h, th, pc, y, xa)
        model_step(X[k], U[k] - h, th, pc, y, xb)
        for i in range(6):
            B[k, i] = (xa[i] - xb[i]) / (2.0 * h)


@njit(cache=True)
def backward(U, X, A, B, w, fw, dt, Fmax, mu, kff, Kn):  # pragma: no cover - jit
    """The backward pass (module docstring): the feed-forward kff (H,) and gains Kn (H, 6) for damping μ."""
    g, HB, Qx, Qux, KK, Vx = np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.zeros(6)
    Hm, HA, Vxx = np.empty((6, 6)), np.empty((6, 6)), np.zeros((6, 6))
    for k in range(U.shape[0] - 1, -1, -1):
        for i in range(6):
            g[i] = 2.0 * dt * w[i] * X[k + 1, i] + Vx[i]
            for j in range(6):
                Hm[i, j] = Vxx[i, j]
            Hm[i, i] += 2.0 * dt * w[i]
        for i in range(6):  # HB = H B_k, HA = H A_k
            s = 0.0
            for m in range(6):
                s += Hm[i, m] * B[k, m]
            HB[i] = s
            for j in range(6):
                s = 0.0
                for m in range(6):
                    s += Hm[i, m] * A[k, m, j]
                HA[i, j] = s
        Qu = 2.0 * dt * fw * U[k]
        Quu = 2.0 * dt * fw
        for i in range(6):
            Qu += B[k, i] * g[i]
            Quu += B[k, i] * HB[i]
        for j in range(6):
            s, s2 = 0.0, 0.0
            for m in range(6):
                s += A[k, m, j] * g[m]
                s2 += HB[m] * A[k, m, j]
            Qx[j], Qux[j] = s, s2
        Qr = Quu + mu
        kk = -Qu / Qr
        for j in range(6):
            KK[j] = -Qux[j] / Qr
        un = U[k] + kk
        if un > Fmax or un < -Fmax:
            kk = (Fmax if un > Fmax else -Fmax) - U[k]
            KK[:] = 0.0
        kff[k] = kk
        for j in range(6):
            Kn[k, j] = KK[j]
            Vx[j] = Qx[j] + KK[j] * Quu * kk + KK[j] * Qu + Qux[j] * kk
        for i in range(6):  # Vxx = A_kᵀ H A_k + Quu KKᵀKK + KKᵀ Qux + Quxᵀ KK, symmetric
            for j in range(i, 6):
                s = 0.0
                for m in range(6):
                    s += A[k, m, i] * HA[m, j]
                v = s + Quu * KK[i] * KK[j] + KK[i] * Qux[j] + Qux[i] * KK[j]
                Vxx[i, j] = v
                Vxx[j, i] = v


@njit(cache=True)
def forward(x0, U, X, kff, Kn, a, th, pc, y, w, fw, Fmax, Un, Xn):  # pragma: no cover - jit
    """The closed-loop forward pass with step length a on the model: fills Un, Xn; returns their cost."""
    dt = pc[6]
    Xn[0] = x0
    Jn = 0.0
    for k in range(U.shape[0]):
        u = U[k] + a * kff[k]
        for i in range(6):
            u += Kn[k, i] * (Xn[k, i] - X[k, i])
        u = min(max(u, -Fmax), Fmax)
        Un[k] = u
        model_step(Xn[k], u, th, pc, y, Xn[k + 1])
        Jn += stage_cost(Xn[k + 1], u, w, fw, dt)
    return Jn


@njit(cache=True)
def improve(x0, U, X, K, th, pc, y, w, fw, Fmax, iters):  # pragma: no cover - jit
    """``iters`` iLQR iterations on the plan (U (H,), X (H+1, 6) from x0, K (H, 6)), in place (module docstring).
    Returns (J, iterations that lowered J)."""
    H = U.shape[0]
    A, B = np.empty((H, 6, 6)), np.empty((H, 6))
    kff, Kn = np.empty(H), np.empty((H, 6))
    Xn, Un = np.empty((H + 1, 6)), np.empty(H)
    J = plan_cost(U, X, w, fw, pc[6])
    mu, done = 1e-6, 0
    for _ in range(iters):
        jacobians(U, X, th, pc, y, A, B)
        accepted = False
        for _attempt in range(6):
            backward(U, X, A, B, w, fw, pc[6], Fmax, mu, kff, Kn)
            for a in ALPHAS:
                Jn = forward(x0, U, X, kff, Kn, a, th, pc, y, w, fw, Fmax, Un, Xn)
                if np.isfinite(Jn) and Jn < J:
                    J = Jn
                    U[:] = Un
                    X[:] = Xn
                    K[:] = Kn
                    accepted = True
                    break
            if accepted:
                mu = max(mu / 10.0, 1e-8)
                done += 1
                break
            mu *= 100.0
        if not accepted:
            break  # no step lowers J: the plan is a local optimum to the line search's resolution
    return J, done
