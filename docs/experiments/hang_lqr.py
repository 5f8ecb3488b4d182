"""Does a better linear gain about the drift-tilted rest damp the links' swing? (with d_ż)

The drift law's link-rate terms (φ̇, θ̇) hold most of its gap to the clairvoyant bound. Its study argued from the
closed-loop modes that a state-feedback gain at the hanging rest could not do much better. This script measures
that instead of arguing it: a wrapper runs the drift law (its observer keeps running and is told the force really
applied), and once a run's links have settled near a drift-tilted equilibrium it switches that run to a discrete
LQR about that equilibrium, on the reward's own weights:

* equilibrium: for the observer's drift level ŷ [m/s] and a cart coasting at v = c_v·ŷ, the periodic point
  x* = [·, v, φ*, φ̇*, θ*, θ̇*] and force F* [N] with step(x*, F*) + [0, ŷ, 0, 0, 0, 0] = x* + [v·dt, 0, …]
  (5 equations, 5 unknowns, scipy least_squares from the nearest of φ, θ ∈ {0, ±π, ±2π, …});
* model: the Jacobians of the engine's RK4 step by central differences; the drift level as a seventh state
  (δy_{k+1} = (1 − κ dt) δy_k) entering ż, so its gain is the feed-forward on a change of ŷ;
* cost: Q = diag(reward weights) on [z − z_r, ż, φ, φ̇, θ, θ̇] − x* (z_r moving at v from the switch), R = 0.1;
* plant: the run's true springs and dampings (``--plant true``, an oracle: the question is whether the gain can
  help at all) or the nominal springs with the observer's β̂ (``--plant nominal``, causal).

Runs of a tuning seed only; prints the cost per run by term for the drift law and the switched law: over the whole
episode, over the steps where the LQR acts, and from each run's first switch on, with the paired gain split by
whether a run was ever handed back to the law (a swing past ``leave`` rad from the equilibrium, or a redesign
whose equilibrium lies beyond ``enter`` rad of the state).

    python docs/experiments/hang_lqr.py --seed 1000 --runs 100 [--plant true] [--coast 1.8] [--enter 0.6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.optimize import least_squares

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.base import Controller
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

TERMS = ("z", "ż", "φ", "φ̇", "θ", "θ̇")


def step1(x, F, p, dt, y):
    """The engine's step of one run without the φ̇, θ̇ noise: RK4, then ŷ added to ż."""
    out = rk4_step(x, F, p, dt)
    out = np.array(out, dtype=float)
    out[1] += y
    return out


def equilibrium(p, dt, y, v, phi0, th0):
    """The periodic point (x*, F*) for drift level y and coasting speed v near the rest (phi0, th0)."""

    def res(u):
        x = np.array([0.0, v, u[0], u[1], u[2], u[3]])
        nx = step1(x, u[4], p, dt, y)
        return np.array([nx[1] - v, nx[2] - u[0], nx[3] - u[1], nx[4] - u[2], nx[5] - u[3]]) * 100.0

    sol = least_squares(res, [phi0, 0.0, th0, 0.0, 0.0], xtol=1e-12, ftol=1e-12)
    x = np.array([0.0, v, sol.x[0], sol.x[1], sol.x[2], sol.x[3]])
    return x, float(sol.x[4]), float(np.abs(res(sol.x)).max() / 100.0)


def design(p, dt, y, x_eq, F_eq, weights, fw, kappa):
    """The LQR gain K (7,) on [δx, δy] about (x_eq, F_eq)."""
    A, B = np.zeros((6, 6)), np.zeros(6)
    h = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        A[:, j] = (step1(x_eq + e, F_eq, p, dt, y) - step1(x_eq - e, F_eq, p, dt, y)) / (2 * h)
    B[:] = (step1(x_eq, F_eq + h, p, dt, y) - step1(x_eq, F_eq - h, p, dt, y)) / (2 * h)
    Aa = np.zeros((7, 7))
    Aa[:6, :6] = A
    Aa[1, 6] = 1.0
    Aa[6, 6] = 1.0 - kappa * dt
    Ba = np.zeros((7, 1))
    Ba[:6, 0] = B
    Q = np.diag([*weights, 0.0])
    P = solve_discrete_are(Aa, Ba, Q, np.array([[fw]]))
    return np.linalg.solve(fw + Ba.T @ P @ Ba, Ba.T @ P @ Aa)[0]


class HangSwitch(Controller):
    """The drift law, switched per run to an LQR about the drift-tilted equilibrium (module docstring)."""

    def __init__(self, law, sc, plant_mode, coast, enter, redesign, leave):
        self.law, self.sc, self.mode, self.coast = law, sc, plant_mode, coast
        self.enter, self.redesign, self.leave = enter, redesign, leave
        self.w = np.asarray(sc.reward.weights, dtype=float)
        self.fw = float(sc.reward.force_weight)
        self.kappa = float(sc.disturbance.zdot.kappa) if hasattr(sc.disturbance, "zdot") else 0.01
        self.name = "hang_lqr"

    def bind_plant(self, p):
        self.p = p
        self.law.bind_plant(p)

    def bind_disturbance(self, xi):
        self.law.bind_disturbance(xi)

    def reset(self, n):
        self.law.reset(n)
        self.on = np.zeros(n, dtype=bool)
        self.K = np.zeros((n, 7))
        self.xeq = np.zeros((n, 6))
        self.Feq = np.zeros(n)
        self.ydes = np.zeros(n)
        self.zr = np.zeros(n)
        self.designs = 0
        self.k = 0
        self.history: list[np.ndarray] = []  # per step, which runs the LQR drove

    def _plant(self, i):
        p, sc = self.p, self.sc
        if self.mode == "true":
            return sc.plant.replace(**{n: float(np.ravel(getattr(p, n))[i]) for n in UNCERTAIN})
        beta = float(self.law.beta[i])
        b3 = beta - sc.plant.nominal_of("b1") - sc.plant.nominal_of("b2")
        return sc.plant.replace(b3=b3)

    def _design(self, i, x, y):
        """Design run i's gain at drift level y about the equilibrium nearest x, which must lie within ``enter``
        of it (on a redesign too: a swing that has left the linear region hands the run back to the law)."""
        dt = self.sc.sim.dt
        v = self.coast * y
        phi0, th0 = np.pi * np.round(x[2] / np.pi), np.pi * np.round(x[4] / np.pi)
        p = self._plant(i)
        xe, Fe, err = equilibrium(p, dt, y, v, phi0, th0)
        if err > 1e-6 or abs(xe[2] - x[2]) > self.enter or abs(xe[4] - x[4]) > self.enter:
            return False
        self.K[i] = design(p, dt, y, xe, Fe, self.w, self.fw, self.kappa)
        self.xeq[i], self.Feq[i], self.ydes[i] = xe, Fe, y
        self.designs += 1
        return True

    def __call__(self, x):
        u = np.asarray(self.law(x), dtype=float).copy()
        y = self.law.y
        down = (np.cos(x[:, 2]) < 0) | (np.cos(x[:, 4]) < 0)
        if self.k % 5 == 0:
            for i in np.flatnonzero(~self.on & down & (self.law.weight() >= 1.0)):
                calm = abs(x[i, 3]) < 1.5 and abs(x[i, 5]) < 2.5
                if calm and self._design(i, x[i], float(y[i])):
                    self.on[i] = True
                    self.zr[i] = x[i, 0]
        for i in np.flatnonzero(self.on & (np.abs(y - self.ydes) > self.redesign)):
            if not self._design(i, x[i], float(y[i])):
                self.on[i] = False
        i = np.flatnonzero(self.on)
        if i.size:
            e = x[i] - self.xeq[i]
            e[:, 0] = x[i, 0] - self.zr[i]
            far = (np.abs(e[:, 2]) > self.leave) | (np.abs(e[:, 4]) > self.leave)
            dy = (y[i] - self.ydes[i])[:, None]
            ua = self.Feq[i] - np.einsum("nj,nj->n", self.K[i], np.hstack([e, dy]))
            u[i] = np.where(far, u[i], ua)
            self.on[i[far]] = False
            self.zr[i] += self.sc.sim.dt * self.coast * y[i]
        self.law.applied(u)
        self.k += 1
        self.history.append(self.on.copy())
        return u


def split(res, sc, mask):
    """Cost per run by term (N, 7): the six states and the force, over the steps where ``mask`` (N, steps)."""
    tr = res.trajectory
    m = tr["alive"] & mask
    x, F, dt = tr["x"][:, 1:], tr["force"], sc.sim.dt
    w = np.asarray(sc.reward.weights)
    cols = [dt * w[i] * (x[..., i] ** 2 * m).sum(1) for i in range(6)]
    return np.stack([*cols, dt * sc.reward.force_weight * (F ** 2 * m).sum(1)], 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--plant", choices=("true", "nominal"), default="true")
    ap.add_argument("--coast", type=float, default=1.8)
    ap.add_argument("--enter", type=float, default=0.6)
    ap.add_argument("--redesign", type=float, default=0.02)
    ap.add_argument("--leave", type=float, default=1.2)
    a = ap.parse_args()
    register_configs()
    cfg = compose(["controller=drift_law", "disturbance=paper", f"seed={a.seed}"])
    sc = scenario_from_cfg(cfg)
    runs = np.arange(a.runs)
    base = rollout(controller_from_cfg(cfg, sc), sc, a.seed, runs, record=True)
    t0 = time.perf_counter()
    sw = HangSwitch(controller_from_cfg(cfg, sc), sc, a.plant, a.coast, a.enter, a.redesign, a.leave)
    new = rollout(sw, sc, a.seed, runs, record=True)
    el = time.perf_counter() - t0
    on = np.array(sw.history).T  # (N, steps)
    first = np.where(on.any(1), np.argmax(on, 1), on.shape[1])
    after = np.arange(on.shape[1])[None, :] >= first[:, None]
    handed_back = (np.diff(on.astype(int), axis=1) == -1).any(1)
    print(f"seed {a.seed}, runs 0-{a.runs - 1}, with d_ż; plant {a.plant}, coast {a.coast}, enter {a.enter}, "
          f"redesign {a.redesign}, leave {a.leave}; {sw.designs} designs, {el:.0f} s")
    print(f"LQR on {on.sum(1).mean() / 100:.2f} s per run; ever on in {on.any(1).sum()} runs, median switch at "
          f"{np.median(first[on.any(1)]) / 100:.2f} s; handed back to the law in {handed_back.sum()} runs\n")
    cols = [*TERMS, "F"]
    print("| steps | row | " + " | ".join(cols) + " | sum |")
    print("|---|---|" + "---:|" * (len(cols) + 1))
    for lab, m in (("all", np.ones_like(on)), ("LQR on", on), ("from the switch", after)):
        for name, r in (("drift law", base), ("switched", new)):
            c = split(r, sc, m).mean(0)
            print(f"| {lab} | {name} | " + " | ".join(f"{v:.2f}" for v in c) + f" | {c.sum():.2f} |")
    d = new.reward - base.reward
    ci = 1.96 * d.std(ddof=1) / np.sqrt(d.size)
    print(f"\nepisode reward: drift law {base.reward.mean():.2f}, switched {new.reward.mean():.2f}; paired gain "
          f"{d.mean():+.2f} ± {ci:.2f} (normal 95%), median {np.median(d):+.2f}, better on {(d > 0).sum()}/{d.size}")
    for lab, m in (("never handed back", ~handed_back), ("handed back", handed_back)):
        if m.any():
            print(f"  {lab} ({m.sum()} runs): {d[m].mean():+.2f} per run")


if __name__ == "__main__":
    main()
