"""How much of the clairvoyant bound a causal planner reaches with d_ż: a shrinking-horizon certainty-equivalent iLQR.

Per run and every ``replan`` steps, from the measured state, the planner minimises the reward's cost to the end of
the episode, Σ_k dt (Σ_i w_i x_{k+1,i}² + 0.1 F_k²) (raw angles, post-disturbance states, as the engine scores),
over |F_k| ≤ F_max, on the engine's own step (RK4 with the force held, then the disturbance added) with the
disturbance held at its present estimate (certainty equivalence: the drift's future increments, which no causal
controller knows, replaced by their mean 0): ż's sample is the drift law's observer's ŷ [m/s], φ̇'s and θ̇'s are 0.
It is iLQR (Gauss-Newton; the step's Jacobians by central differences; the box on F by clamping the feed-forward and
zeroing the gain of a clamped step; Levenberg-Marquardt μ on Q_uu; a backtracking line search on the closed-loop
forward pass), warm-started from the previous plan shifted and tracked with its own gains, and at step 0 from the
nonlinear law's run on the model. Between re-plans the plan's time-varying feedback u_k + K_k (x − x̄_k) acts.

``--plant true`` plans on each run's drawn plant (an oracle, as ``mpc_oracle``: does a causal planner help at all?),
``--plant nominal`` on the nominal springs with the observer's identified b₁ + b₂ + b₃ (causal), ``--plant adaptive``
on the adaptive law's online estimate of all five (its iterated EKF, fed the force applied; causal). Tuning seeds
only.

    python docs/experiments/ce_planner.py --seed 1000 --runs 50 [--plant true] [--replan 10] [--iters 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.nonlinear import handover_law
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.model.integrators import rk4_one
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

ALPHAS = np.array([1.0, 0.5, 0.25, 0.1, 0.03])


@njit(cache=True)
def step(x, F, th, pc, y, out):
    """The engine's step without the noise's future: RK4 with F held, then y (3,) added to ż, φ̇, θ̇."""
    r = rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4],
                pc[0], pc[1], pc[2], pc[3], pc[4], pc[5], pc[6])
    for i in range(6):
        out[i] = r[i]
    out[1] += y[0]
    out[3] += y[1]
    out[5] += y[2]


@njit(cache=True)
def stage(xn, F, w, fw, dt):
    c = fw * F * F
    for i in range(6):
        c += w[i] * xn[i] * xn[i]
    return dt * c


@njit(cache=True)
def ilqr(x0, U, X, K, th, pc, y, w, fw, Fmax, iters, alphas):  # pragma: no cover - jit
    """Improve the plan (U (H,), X (H+1, 6) its states from x0, K (H, 6) its gains) in place by ``iters`` iLQR
    iterations; returns the plan's cost."""
    H = U.shape[0]
    dt = pc[6]
    A = np.empty((H, 6, 6))
    B = np.empty((H, 6))
    kff = np.empty(H)
    Kn = np.empty((H, 6))
    xa = np.empty(6)
    xb = np.empty(6)
    xt = np.empty(6)
    Xn = np.empty((H + 1, 6))
    Un = np.empty(H)
    J = 0.0
    for k in range(H):
        J += stage(X[k + 1], U[k], w, fw, dt)
    mu = 1e-6
    h = 1e-6
    for _ in range(iters):
        for k in range(H):
            for j in range(6):
                for i in range(6):
                    xt[i] = X[k, i]
                xt[j] += h
                step(xt, U[k], th, pc, y, xa)
                xt[j] -= 2 * h
                step(xt, U[k], th, pc, y, xb)
                for i in range(6):
                    A[k, i, j] = (xa[i] - xb[i]) / (2 * h)
            step(X[k], U[k] + h, th, pc, y, xa)
            step(X[k], U[k] - h, th, pc, y, xb)
            for i in range(6):
                B[k, i] = (xa[i] - xb[i]) / (2 * h)
        for _attempt in range(6):
            Vx = np.zeros(6)
            Vxx = np.zeros((6, 6))
            for k in range(H - 1, -1, -1):
                g = 2 * dt * w * X[k + 1] + Vx
                Hm = Vxx.copy()
                for i in range(6):
                    Hm[i, i] += 2 * dt * w[i]
                Ak = A[k]
                Bk = B[k]
                HB = Hm @ Bk
                Qx = Ak.T @ g
                Qu = Bk @ g + 2 * dt * fw * U[k]
                Qxx = Ak.T @ Hm @ Ak
                Quu = Bk @ HB + 2 * dt * fw
                Qux = HB @ Ak
                Qr = Quu + mu
                kk = -Qu / Qr
                KK = -Qux / Qr
                un = U[k] + kk
                if un > Fmax:
                    kk = Fmax - U[k]
                    KK[:] = 0.0
                elif un < -Fmax:
                    kk = -Fmax - U[k]
                    KK[:] = 0.0
                kff[k] = kk
                Kn[k] = KK
                Vx = Qx + KK * (Quu * kk) + KK * Qu + Qux * kk
                Vxx = Qxx + Quu * np.outer(KK, KK) + np.outer(KK, Qux) + np.outer(Qux, KK)
                Vxx = 0.5 * (Vxx + Vxx.T)
            accepted = False
            for a in alphas:
                Xn[0] = x0
                Jn = 0.0
                for k in range(H):
                    u = U[k] + a * kff[k]
                    for i in range(6):
                        u += Kn[k, i] * (Xn[k, i] - X[k, i])
                    u = min(max(u, -Fmax), Fmax)
                    Un[k] = u
                    step(Xn[k], u, th, pc, y, Xn[k + 1])
                    Jn += stage(Xn[k + 1], u, w, fw, dt)
                if np.isfinite(Jn) and Jn < J:
                    J = Jn
                    U[:] = Un
                    X[:] = Xn
                    K[:] = Kn
                    accepted = True
                    break
            if accepted:
                mu = max(mu / 10.0, 1e-8)
                break
            mu *= 100.0
    return J


@njit(cache=True)
def track(x0, U, X, K, th, pc, y, Fmax):  # pragma: no cover - jit
    """The plan (U, X, K) re-rolled from x0 with its own gains (the warm start after a re-plan's shift)."""
    H = U.shape[0]
    Xn = np.empty((H + 1, 6))
    Xn[0] = x0
    for k in range(H):
        u = U[k]
        for i in range(6):
            u += K[k, i] * (Xn[k, i] - X[k, i])
        U[k] = min(max(u, -Fmax), Fmax)
        step(Xn[k], U[k], th, pc, y, Xn[k + 1])
    X[:] = Xn


class CEPlanner(Controller):
    """Shrinking-horizon certainty-equivalent iLQR on the drift law's observer (module docstring)."""

    def __init__(self, observer_law, sc, plant_mode, replan, iters, first_iters):
        self.obs, self.sc, self.mode = observer_law, sc, plant_mode
        self.ad = None
        if plant_mode == "adaptive":
            from fipwc_cli.controllers.adaptive import build_adaptive

            self.ad = build_adaptive({"name": "adaptive"}, sc)  # its filter only; its force is not used
        self.replan, self.iters, self.first_iters = replan, iters, first_iters
        self.w = np.asarray(sc.reward.weights, dtype=float)
        self.fw = float(sc.reward.force_weight)
        self.Fmax = float(sc.sim.F_max) if sc.sim.F_max is not None else 1e9
        self.pc = plant_constants(sc.plant, sc.sim.dt)
        self.S = sc.sim.steps
        self.law = handover_law(None)
        self.name = "ce_planner"
        self.solve_s = 0.0

    def bind_plant(self, p):
        self.p = p
        self.obs.bind_plant(p)

    def bind_disturbance(self, xi):
        self.obs.bind_disturbance(xi)

    def reset(self, n):
        self.obs.reset(n)
        if self.ad is not None:
            self.ad.reset(n)
        self.n, self.k = n, 0
        self.U = [None] * n
        self.X = [None] * n
        self.K = [None] * n
        self.k0 = np.zeros(n, dtype=int)
        self.fresh = 0

    def _theta(self, i):
        if self.mode == "true":
            return np.array([float(np.ravel(getattr(self.p, nm))[i]) for nm in UNCERTAIN])
        if self.mode == "adaptive":
            est = self.ad.estimates()
            return np.array([float(est[nm][0][i]) for nm in UNCERTAIN])
        pl = self.sc.plant
        b3 = float(self.obs.beta[i]) - pl.nominal_of("b1") - pl.nominal_of("b2")
        return np.array([pl.nominal_of("k1"), pl.nominal_of("k2"), pl.nominal_of("b1"), pl.nominal_of("b2"), b3])

    def _initial(self, x, th, y, H):
        """The nonlinear law's run on the model from x (n, 6) for H steps with the disturbance y (n, 3) held:
        forces (n, H), states (n, H+1, 6)."""
        n = x.shape[0]
        U, X = np.zeros((n, H)), np.zeros((n, H + 1, 6))
        X[:, 0] = x
        out = np.empty(6)
        for k in range(H):
            U[:, k] = np.clip(self.law(X[:, k]), -self.Fmax, self.Fmax)
            for i in range(n):
                step(X[i, k], U[i, k], th[i], self.pc, y[i], out)
                X[i, k + 1] = out
        return U, X

    def _cost(self, U, X):
        return self.sc.sim.dt * float((X[1:] ** 2 @ self.w).sum() + self.fw * (U ** 2).sum())

    def __call__(self, x):
        _ = self.obs(x)  # the observer's ŷ, β̂ after this state
        if self.ad is not None:
            _ = self.ad(x)  # the filter's θ̂ after this state
        k = self.k
        t0 = time.perf_counter()
        if k % self.replan == 0:
            ths = np.array([self._theta(i) for i in range(self.n)])
            ys = np.zeros((self.n, 3))
            ys[:, 0] = self.obs.y
            U0, X0 = self._initial(x, ths, ys, self.S - k)  # a fresh warm start: the law on the model
            for i in range(self.n):
                y = ys[i]
                U, X, K = U0[i].copy(), X0[i].copy(), np.zeros((self.S - k, 6))
                its = self.first_iters
                if k > 0:  # the previous plan, shifted and tracked with its gains, if it is the better start
                    s = k - self.k0[i]
                    Up, Xp, Kp = self.U[i][s:].copy(), self.X[i][s:].copy(), self.K[i][s:].copy()
                    track(x[i], Up, Xp, Kp, ths[i], self.pc, y, self.Fmax)
                    if self._cost(Up, Xp) <= self._cost(U, X):
                        U, X, K, its = Up, Xp, Kp, self.iters
                    else:
                        self.fresh += 1
                ilqr(x[i], U, X, K, ths[i], self.pc, y, self.w, self.fw, self.Fmax, its, ALPHAS)
                self.U[i], self.X[i], self.K[i], self.k0[i] = U, X, K, k
        u = np.empty(self.n)
        for i in range(self.n):
            s = k - self.k0[i]
            u[i] = self.U[i][s] + self.K[i][s] @ (x[i] - self.X[i][s])
        u = np.clip(u, -self.Fmax, self.Fmax)
        self.obs.applied(u)
        if self.ad is not None:
            self.ad.applied(u)
        self.solve_s += time.perf_counter() - t0
        self.k += 1
        return u


TERMS = ("z", "ż", "φ", "φ̇", "θ", "θ̇")


def costs(res, sc):
    """Cost per run by term (N, 7): the six states and the force."""
    tr = res.trajectory
    m = tr["alive"]
    x, F, dt = tr["x"][:, 1:], tr["force"], sc.sim.dt
    w = np.asarray(sc.reward.weights)
    cols = [dt * w[i] * (x[..., i] ** 2 * m).sum(1) for i in range(6)]
    return np.stack([*cols, dt * sc.reward.force_weight * (F ** 2 * m).sum(1)], 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--first", type=int, default=0, help="first run index")
    ap.add_argument("--plant", choices=("true", "nominal", "adaptive"), default="true")
    ap.add_argument("--replan", type=int, default=10)
    ap.add_argument("--iters", type=int, default=2)
    ap.add_argument("--first-iters", type=int, default=20)
    ap.add_argument("--bound", action="store_true", help="also the clairvoyant bound on the same runs")
    a = ap.parse_args()
    register_configs()
    cfg = compose(["controller=drift_law", "disturbance=paper", f"seed={a.seed}"])
    sc = scenario_from_cfg(cfg)
    runs = np.arange(a.first, a.first + a.runs)
    rows = {"drift law": rollout(controller_from_cfg(cfg, sc), sc, a.seed, runs, record=True)}
    t0 = time.perf_counter()
    pl = CEPlanner(controller_from_cfg(cfg, sc), sc, a.plant, a.replan, a.iters, a.first_iters)
    rows[f"CE iLQR ({a.plant} plant)"] = rollout(pl, sc, a.seed, runs, record=True)
    el = time.perf_counter() - t0
    if a.bound:
        bcfg = compose(["controller=clairvoyant", "disturbance=paper", f"seed={a.seed}"])
        rows["clairvoyant bound"] = rollout(controller_from_cfg(bcfg, sc), sc, a.seed, runs, record=True)
    print(f"seed {a.seed}, runs {runs[0]}-{runs[-1]}, with d_ż; replan every {a.replan} steps, {a.iters} iLQR "
          f"iterations per re-plan ({a.first_iters} from a fresh start: step 0, and the {pl.fresh} re-plans where "
          f"the law's run on the model beat the previous plan); planner {el:.0f} s ({el / a.runs:.1f} s per run)\n")
    print("| row | " + " | ".join([*TERMS, "F"]) + " | reward |")
    print("|---|" + "---:|" * 8)
    for name, r in rows.items():
        c = costs(r, sc).mean(0)
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in c) + f" | {r.reward.mean():.2f} |")
    base = rows["drift law"].reward
    for name, r in list(rows.items())[1:]:
        d = r.reward - base
        print(f"\n{name} − drift law: {d.mean():+.2f} ± {1.96 * d.std(ddof=1) / np.sqrt(d.size):.2f} (normal 95%), "
              f"median {np.median(d):+.2f}, better on {(d > 0).sum()}/{d.size}")


if __name__ == "__main__":
    main()
