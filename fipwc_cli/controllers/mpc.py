r"""Nonlinear model-predictive control on CasADi (``controller=mpc``, and ``controller=mpc_hybrid``).

Units are SI throughout (m, rad, s, N); ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z.

**Prediction model.** The project's own RK4 step (:func:`fipwc_cli.model.integrators.rk4_one`, the one copy of
the physics) evaluated on CasADi ``SX`` symbols: its scalar-style functions only use arithmetic and ``np.sin``/
``np.cos``, which numpy hands to CasADi's ``sin``/``cos``, so no equation is written out here. As in the engine
(:mod:`fipwc_cli.transition`), each step is

    x_{j+1} = RK4(x_j, F_j; θ) + E ŷ_j,      ŷ_j = on·(a ŷ_{j−1} + c)   (``forecast: mean``)

with ``E`` the selector of (ż, φ̇, θ̇), ``(a, c, on)`` the OU coefficients of the scenario and ŷ_{−1} the last OU
sample, inferred from the last state change (``forecast: hold`` keeps it constant ahead, ``none`` predicts zero).
``model: linear`` replaces the step by its Jacobian at x = 0, F = 0 (exact, by CasADi's AD of the same step); it
exists for the test that the MPC equals the LQR.

**Optimal control problem** (multiple shooting on the ``hold``-step intervals, solved by ``solver``, IPOPT or
CasADi's ``sqpmethod``; warm-started from the last plan shifted, or from a rollout of the nonlinear law):

    min  Σ_{j=1}^{H} dt (Σᵢ wᵢ x_{j,i}² + w_F F_{j−1}²) + T(x_H)        (the paper's reward, sign flipped)
    s.t. the prediction model,  F piecewise constant over ``hold`` steps,  |F| ≤ F_max  (none if F_max is null)

with H = ``horizon`` steps. The terminal cost T is ``none``; ``lqr``, ``dt·x_Hᵀ(S − Q)x_H`` with S the discrete
Riccati solution of the nominal linearised step (Q = diag(w), R = w_F) — with it, the linear model and no force
limit, the first move equals the LQR's ``−K x`` for any horizon (tested); or ``rest``,
``t_rem·(w_z z_H² + w_φ φ_H² + w_θ θ_H²)`` with t_rem the episode time left after the horizon: the posture at the
end of the horizon is priced as if the pendulum lay there for the rest of the run (the raw reward on unwrapped
angles makes a beam resting at 3π cost about 90 per second). ``angle_limit`` [rad] adds the soft penalty
``angle_weight · Σ_j dt (max(0, |φ_j| − lim)² + max(0, |θ_j| − lim)²)`` against the links going over.

**Plant input** (``plant``): ``nominal`` parameters; ``adaptive``, the online estimate of
:mod:`fipwc_cli.controllers.adaptive`'s filter (that controller runs alongside, its own force unused and its
record of the applied force overwritten with this controller's, so its filter sees the true input); or ``true``,
each run's drawn plant (an **oracle**: its label must say so, and the engine must hand it the chunk's drawn plant
through :meth:`MPCController.bind_plant` before the chunk starts).

**Re-planning.** Every ``replan`` steps each live run's problem is solved; in between the plan's forces are applied
open loop. ``base: nonlinear`` (``controller=mpc_hybrid``) plans a correction δ on top of the nonlinear law instead:
F = law(x) + δ, with the law evaluated on every predicted step (and on every measured step when applied), so the law
keeps its posture feedback at every step and the MPC damps the swing and saves force around it; δ = 0 (the law
itself) is always feasible; with a force limit, |law(x_j) + δ| ≤ F_max holds on every predicted step.

**Handover.** A solve that fails (the solver's status, an exception, a non-finite plan) or that takes longer than
``max_solve_time`` seconds (wall clock; null: no limit, which keeps results reproducible bit for bit) hands the
steps up to the next re-plan to the nonlinear law (``handover_params``; null: conf/controller/nonlinear.yaml), and
is counted per run (:meth:`MPCController.run_stats`, ``solver_failures``). A study never aborts on it. With
``drift_handover`` [m/s] set, a run whose inferred ż sample |ŷ_ż| once exceeds it is handed to the nonlinear law for
the rest of the episode (as ``controller=adaptive`` does): past the links' critical drift no near-upright rest state
exists, and the law's posture loses less there than the short-horizon plan (docs/experiments/mpc_floor.md).

Each run is solved on its own, from its own warm start, so a run gives the same result in any chunk size.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fipwc_cli.controllers.base import Controller, saturate
from fipwc_cli.controllers.nonlinear import NonlinearLaw, handover_law
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import RATE_INDICES, m_phi_of
from fipwc_cli.model.integrators import rk4_one, rk4_step
from fipwc_cli.model.params import UNCERTAIN

NX = 6
NP = 5
NY = 3

PLANTS = ("nominal", "adaptive", "true")
MODELS = ("nonlinear", "linear")
FORECASTS = ("mean", "hold", "none")
TERMINALS = ("none", "lqr", "rest")
BASES = ("none", "nonlinear")

DEFAULTS: dict[str, Any] = {
    "name": "mpc",
    "label": None,
    "plant": "nominal",
    "model": "nonlinear",
    "horizon": 50,
    "hold": 5,
    "replan": 5,
    "forecast": "mean",
    "terminal": "none",
    "angle_limit": None,
    "angle_weight": 100.0,
    "base": "none",
    "delta_max": None,
    "warm_start": True,
    "solver": "sqpmethod",
    "solver_options": {},
    "max_solve_time": None,
    "drift_handover": None,
    "handover_params": None,
    "adaptive": {},
}
KEYS = frozenset(DEFAULTS)

SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "sqpmethod": {"qpsol": "qrqp", "max_iter": 25, "print_time": False, "print_header": False,
                  "show_eval_warnings": False,
                  "print_iteration": False, "print_status": False,
                  "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                    "error_on_fail": False}},
    "ipopt": {"print_time": False, "show_eval_warnings": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
              "ipopt.max_iter": 100, "ipopt.tol": 1e-6, "ipopt.warm_start_init_point": "yes"},
}
"""Solver options merged under ``solver_options`` (one level deep for dict values such as ``qpsol_options``)."""


@dataclass
class MPCConf:
    """The ``controller=mpc`` node's keys and types (values checked by :func:`build_mpc`; defaults as
    :data:`DEFAULTS` and ``conf/controller/mpc.yaml``)."""

    name: str = "mpc"
    label: str | None = None
    plant: str = "nominal"  # nominal | adaptive | true (an oracle)
    model: str = "nonlinear"  # nonlinear (the RK4 step) | linear (its Jacobian at 0)
    horizon: int = 50  # steps of dt
    hold: int = 5  # steps each planned force is held (divides horizon)
    replan: int = 5  # steps between solves (≤ horizon)
    forecast: str = "mean"  # OU samples ahead: mean | hold | none
    terminal: str = "none"  # none | lqr | rest
    angle_limit: float | None = None  # rad; soft limit on |φ|, |θ| in the prediction
    angle_weight: float = 100.0  # weight of that penalty
    base: str = "none"  # none | nonlinear (plan a correction on top of the nonlinear law)
    delta_max: float | None = None  # N; bound on that correction (base: nonlinear); null: none
    warm_start: bool = True
    solver: str = "sqpmethod"  # sqpmethod | ipopt (any CasADi nlpsol plugin)
    solver_options: dict[str, Any] = field(default_factory=dict)
    max_solve_time: float | None = None  # s; slower solves are handed over (null: no limit)
    drift_handover: float | None = None  # m/s; once the inferred |y_ż| exceeds it, the law for the rest of the run
    handover_params: dict[str, float] | None = None  # null: conf/controller/nonlinear.yaml
    adaptive: dict[str, Any] = field(default_factory=dict)  # options of the adaptive filter (plant: adaptive)


@dataclass
class MPCHybridConf(MPCConf):
    """``controller=mpc_hybrid``: the same keys, with ``base: nonlinear`` by default."""

    name: str = "mpc_hybrid"
    base: str = "nonlinear"


def _casadi():
    import casadi as ca

    return ca


def _sym_step(ca, x, F, th, pc, dt):
    """The project's RK4 step on CasADi symbols (x (6,1), F scalar, th (5,1)); returns a (6,1) SX."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # casadi's note on numpy ufuncs called on its symbols
        s = rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4], *pc, dt)
    return ca.vertcat(*s)


def _sym_law(law: NonlinearLaw, x):
    """The nonlinear law on a (6,1) SX state (the same numpy code, on an object array)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return law(np.array([[x[i] for i in range(NX)]], dtype=object))[0]


class _Problem:
    """The NLP of one configuration, built once: parameters ``[x0 (6), θ (5), y (3), t_rem]``."""

    def __init__(self, *, pc, dt, weights, fw, horizon, hold, ou, forecast, F_max, model, terminal, S, angle_limit,
                 angle_weight, base_law: NonlinearLaw | None, guess_law: NonlinearLaw, solver, options,
                 delta_max: float | None = None):
        ca = _casadi()
        self.ca = ca
        self.hold, self.nc, self.horizon = hold, horizon // hold, horizon
        self.hybrid = base_law is not None
        nc = self.nc
        a, c, on = (np.asarray(v, dtype=float) for v in ou)
        w = np.asarray(weights, dtype=float)
        xs, Fs, ths = ca.SX.sym("x", NX), ca.SX.sym("F"), ca.SX.sym("th", NP)
        stepx = _sym_step(ca, xs, Fs, ths, pc, dt)
        if model == "linear":
            Aj = ca.substitute(ca.jacobian(stepx, xs), ca.vertcat(xs, Fs), ca.DM.zeros(NX + 1))
            Bj = ca.substitute(ca.jacobian(stepx, Fs), ca.vertcat(xs, Fs), ca.DM.zeros(NX + 1))
            stepx = ca.mtimes(Aj, xs) + Bj * Fs
        step = ca.Function("step", [xs, Fs, ths], [stepx])
        self.step = step
        P = ca.SX.sym("P", NX + NP + NY + 1)
        x0, th, y, trem = P[:NX], P[NX:NX + NP], P[NX + NP:NX + NP + NY], P[-1]
        U = ca.SX.sym("U", nc)
        X = ca.SX.sym("X", NX, nc)
        J = 0
        g, lbg, ubg = [], [], []
        xc = x0
        yk = y
        E = np.zeros((NX, NY))
        for ch, r in enumerate(RATE_INDICES):
            E[r, ch] = 1.0
        # the same recursion, numerically, for the initial guess: the law (or δ = 0) rolled out
        gx = x0
        gy = y
        gU, gX = [], []
        bounded = F_max is not None
        for i in range(nc):
            xi = xc
            gstart = gx
            for _ in range(hold):
                if forecast == "mean":
                    yk = on * (a * yk + c)
                    gy = on * (a * gy + c)
                elif forecast == "none":
                    yk = 0 * yk
                    gy = 0 * gy
                if self.hybrid:
                    F = _sym_law(base_law, xi) + U[i]
                    gF = _sym_law(base_law, gx)
                    if bounded:
                        g.append(F)
                        lbg.append(-F_max)
                        ubg.append(F_max)
                        gF = ca.fmin(ca.fmax(gF, -F_max), F_max)
                else:
                    F = U[i]
                    gF = _sym_law(guess_law, gstart)
                    if bounded:
                        gF = ca.fmin(ca.fmax(gF, -F_max), F_max)
                xi = step(xi, F, th) + ca.mtimes(ca.DM(E), yk)
                gx = step(gx, gF, th) + ca.mtimes(ca.DM(E), gy)
                J += dt * (ca.dot(ca.DM(w), xi ** 2) + fw * F ** 2)
                if angle_limit is not None:
                    for ang in (xi[2], xi[4]):
                        J += dt * angle_weight * ca.fmax(0, ca.fabs(ang) - angle_limit) ** 2
            gU.append(0 * gF if self.hybrid else gF)
            gX.append(gx)
            g.append(xi - X[:, i])
            lbg += [0.0] * NX
            ubg += [0.0] * NX
            xc = X[:, i]
        xN = X[:, nc - 1]
        if terminal == "lqr":
            J += dt * ca.bilin(ca.DM(S - np.diag(w)), xN, xN)
        elif terminal == "rest":
            J += trem * (w[0] * xN[0] ** 2 + w[2] * xN[2] ** 2 + w[4] * xN[4] ** 2)
        self.nv = nc + NX * nc
        wv = ca.vertcat(U, ca.vec(X))
        nlp = {"x": wv, "p": P, "f": J, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("mpc", solver, nlp, options)
        self.guess = ca.Function("guess", [P], [ca.vertcat(ca.vertcat(*gU), ca.vec(ca.horzcat(*gX)))])
        self.lbx = np.full(self.nv, -np.inf)
        self.ubx = np.full(self.nv, np.inf)
        if bounded and not self.hybrid:
            self.lbx[:nc] = -F_max
            self.ubx[:nc] = F_max
        if self.hybrid and delta_max is not None:
            self.lbx[:nc] = -delta_max
            self.ubx[:nc] = delta_max
        self.lbg = np.asarray(lbg, dtype=float)
        self.ubg = np.asarray(ubg, dtype=float)
        self.ng = len(lbg)

    def solve(self, p: np.ndarray, w0: np.ndarray, lam_g: np.ndarray | None, lam_x: np.ndarray | None):
        """One solve: ``(ok, w, lam_g, lam_x, status, seconds)``; exceptions count as failures."""
        args = {"x0": w0, "p": p, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if lam_g is not None:
            args["lam_g0"] = lam_g
            args["lam_x0"] = lam_x
        t0 = time.perf_counter()
        try:
            r = self.solver(**args)
        except RuntimeError as e:
            return False, None, None, None, str(e).strip().splitlines()[-1], time.perf_counter() - t0
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        wv = np.asarray(r["x"]).ravel()
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(wv)))
        return ok, wv, np.asarray(r["lam_g"]).ravel(), np.asarray(r["lam_x"]).ravel(), str(
            st.get("return_status", "")), dt

    def shift(self, wv: np.ndarray, intervals: int) -> np.ndarray:
        """The last plan moved ``intervals`` intervals ahead, the last interval repeated (the warm start)."""
        nc = self.nc
        s = min(max(intervals, 0), nc - 1) if nc > 1 else 0
        if s == 0:
            return wv.copy()
        U = wv[:nc]
        X = wv[nc:].reshape(nc, NX)
        U2 = np.r_[U[s:], np.repeat(U[-1:], s)]
        X2 = np.r_[X[s:], np.repeat(X[-1:], s, axis=0)]
        return np.r_[U2, X2.ravel()]


class MPCController(Controller):
    """The MPC of the module docstring over a chunk of runs (per-run plans, warm starts and counts)."""

    def __init__(self, *, problem: _Problem, plant: str, nominal: np.ndarray, sc, law: NonlinearLaw, replan: int,
                 warm_start: bool, max_solve_time: float | None, adaptive=None, drift: float | None = None,
                 name: str = "mpc") -> None:
        self.name = name
        self.problem = problem
        self.plant = plant
        self.nominal = np.asarray(nominal, dtype=float)
        self.sc = sc
        self.dt = float(sc.sim.dt)
        self.steps = int(sc.sim.steps)
        self.F_max = sc.sim.F_max
        self.law = law
        self.replan = int(replan)
        self.warm = bool(warm_start)
        self.max_solve_time = max_solve_time
        self.drift = drift
        self.adaptive = adaptive
        self.y0 = sc.disturbance.initial(1)[0].copy()
        self.bound_theta: np.ndarray | None = None
        self.force_failure = False  # tests: every solve is treated as failed (the handover path)
        self.reset(1)

    # -- per-chunk state ---------------------------------------------------------------------------------
    def bind_plant(self, p) -> None:
        """Give the oracle (``plant: true``) the chunk's drawn plant: ``p`` a PlantParams with (N,) arrays."""
        self.bound_theta = np.stack([np.broadcast_to(np.asarray(getattr(p, nm), dtype=float),
                                                     np.broadcast_shapes(*(np.shape(getattr(p, m))
                                                                           for m in UNCERTAIN)))
                                     for nm in UNCERTAIN], -1)

    def reset(self, n: int) -> None:
        self.n = n
        self.k = 0
        self.xprev = np.zeros((n, NX))
        self.Fprev = np.zeros(n)
        self.yhat = np.broadcast_to(self.y0, (n, NY)).copy()
        self.plan = np.zeros((n, self.problem.horizon))
        self.plan_ok = np.zeros(n, dtype=bool)
        self.plan_k = np.zeros(n, dtype=np.int64)
        self.sol: list[np.ndarray | None] = [None] * n
        self.lam: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n
        self.failures = np.zeros(n, dtype=np.int64)
        self.latched = np.zeros(n, dtype=bool)
        self.solves = np.zeros(n, dtype=np.int64)
        self.solve_time = np.zeros(n)
        self.solve_time_max = np.zeros(n)
        self.last_status: list[str] = [""] * n
        self._solve_log: list[float] = []
        if self.adaptive is not None:
            self.adaptive.reset(n)

    def run_stats(self) -> dict[str, np.ndarray]:
        """Per-run counts of the current chunk: ``solver_failures`` (solves handed to the law), ``solves``,
        ``drift_handover`` (handed to the law for good), ``solve_time_s`` (total wall time of the solves) and
        ``solve_time_max_s``."""
        return {"solver_failures": self.failures.copy(), "solves": self.solves.copy(),
                "drift_handover": self.latched.copy(), "solve_time_s": self.solve_time.copy(),
                "solve_time_max_s": self.solve_time_max.copy()}

    def applied(self, u: np.ndarray) -> None:
        """The force really requested this step when it is not this law's own (a residual policy on the MPC):
        its drift inference, its handover and (``plant: adaptive``) its filter must see the force applied, not
        the MPC's own; ``u`` (N,) [N] before saturation, saturated here as the engine saturates it."""
        self.Fprev = saturate(np.asarray(u, dtype=float).reshape(self.n).copy(), self.F_max)
        if self.adaptive is not None:
            self.adaptive.applied(self.Fprev)

    @property
    def solve_times(self) -> np.ndarray:
        """Wall time of every solve of the current chunk, in order [s] (the benchmark's figures)."""
        return np.asarray(self._solve_log, dtype=float)

    # -- the plant input ---------------------------------------------------------------------------------
    def _theta(self) -> np.ndarray:
        if self.plant == "true":
            if self.bound_theta is None or self.bound_theta.shape[0] != self.n:
                raise ControllerError("controller.plant=true (an oracle) needs the chunk's drawn plant: call "
                                      "controller.bind_plant(p) before the chunk")
            return self.bound_theta
        if self.plant == "adaptive":
            est = self.adaptive.estimates()
            return np.stack([est[nm][0] for nm in UNCERTAIN], -1)
        return np.broadcast_to(self.nominal, (self.n, NP))

    def _infer_y(self, x: np.ndarray, theta: np.ndarray) -> None:
        """The last OU sample, from ``x_k − RK4(x_{k−1}, F_{k−1}; θ)`` on the rates (exact with the true θ)."""
        if self.plant == "adaptive":
            self.yhat = np.asarray(self.adaptive.yhat, dtype=float).copy()
            return
        p = self.sc.plant.replace(**{nm: np.ascontiguousarray(theta[:, j]) for j, nm in enumerate(UNCERTAIN)})
        pred = rk4_step(self.xprev, self.Fprev, p, self.dt)
        y = x[:, list(RATE_INDICES)] - pred[:, list(RATE_INDICES)]
        good = np.all(np.isfinite(y), axis=1)
        self.yhat[good] = y[good]

    # -- the law -------------------------------------------------------------------------------------------
    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n, NX):
            raise ValueError(f"mpc controller was reset for {self.n} runs but got states of shape {x.shape}; "
                             "call reset(n) first")
        k = self.k
        unl = np.asarray(self.law(x), dtype=float)
        if self.adaptive is not None:
            self.adaptive(x)
        theta = self._theta()
        alive = np.all(np.isfinite(x), axis=1)
        if k > 0:
            self._infer_y(x, theta)
            alive &= np.any(x != self.xprev, axis=1)  # a diverged run is frozen by the engine
        if self.drift is not None:
            self.latched |= np.abs(self.yhat[:, 0]) > self.drift
            self.plan_ok[self.latched] = False
            alive &= ~self.latched
        if k % self.replan == 0:
            trem = max(self.steps - k - self.problem.horizon, 0) * self.dt
            for i in np.flatnonzero(alive):
                self._solve(i, k, x[i], theta[i], self.yhat[i], trem)
            self.plan_ok[~alive] = False
        j = np.minimum(k - self.plan_k, self.problem.horizon - 1)
        planned = self.plan[np.arange(self.n), j]
        if self.problem.hybrid:
            u = np.where(self.plan_ok, unl + planned, unl)
        else:
            u = np.where(self.plan_ok, planned, unl)
        self.xprev = x.copy()
        self.Fprev = saturate(u.copy(), self.F_max)
        if self.adaptive is not None:
            self.adaptive.applied(self.Fprev)  # its filter must see the force that was applied
        self.k += 1
        return u

    def _solve(self, i: int, k: int, xi, th, y, trem: float) -> None:
        pr = self.problem
        p = np.r_[xi, th, y, trem]
        prev = self.sol[i]
        if self.warm and prev is not None:
            w0 = pr.shift(prev, (k - self.plan_k[i]) // pr.hold)
            lam = self.lam[i]
        else:
            w0 = np.asarray(pr.guess(p)).ravel()
            lam = None
        ok, wv, lg, lx, status, secs = pr.solve(p, w0, *(lam if lam is not None else (None, None)))
        self.solves[i] += 1
        self._solve_log.append(secs)
        self.solve_time[i] += secs
        self.solve_time_max[i] = max(self.solve_time_max[i], secs)
        if self.max_solve_time is not None and secs > self.max_solve_time:
            ok, status = False, f"slower than controller.max_solve_time ({secs:.3f} s)"
        if self.force_failure:
            ok, status = False, "forced failure (test)"
        self.last_status[i] = status
        if not ok:
            self.failures[i] += 1
            self.plan_ok[i] = False
            self.sol[i] = None
            self.lam[i] = None
            return
        self.sol[i] = wv
        self.lam[i] = (lg, lx)
        self.plan[i] = np.repeat(wv[:pr.nc], pr.hold)
        self.plan_ok[i] = True
        self.plan_k[i] = k

    def __repr__(self) -> str:
        pr = self.problem
        return (f"MPCController(plant={self.plant!r}, horizon={pr.horizon}, hold={pr.hold}, replan={self.replan}, "
                f"hybrid={pr.hybrid})")


# --------------------------------------------------------------------------- the builder
def _int(c: dict, key: str, lo: int = 1) -> int:
    v = c[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ControllerError(f"controller.{key} must be an integer ≥ {lo} (steps of dt), got {v!r}; "
                              f"e.g. controller.{key}={DEFAULTS[key]}")
    return v


def _choice(c: dict, key: str, choices) -> str:
    if c[key] not in choices:
        raise ControllerError(f"controller.{key} must be one of {list(choices)}, got {c[key]!r}")
    return c[key]


def _merge_options(solver: str, user: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SOLVER_DEFAULTS.get(solver, {}).items()}
    for k, v in user.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def _one_line(e: Exception) -> str:
    lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()]
    for ln in lines:
        if "option" in ln.lower():
            return ln
    return lines[-1] if lines else repr(e)


def _dare_nominal(step_fn, nominal, weights, fw):
    """S of the discrete Riccati equation of the nominal linearised RK4 step (Q = diag(w), R = w_F)."""
    import scipy.linalg

    ca = _casadi()
    xs, Fs = ca.SX.sym("x", NX), ca.SX.sym("F")
    out = step_fn(xs, Fs, ca.DM(nominal))
    A = np.asarray(ca.Function("A", [xs, Fs], [ca.jacobian(out, xs)])(np.zeros(NX), 0.0))
    B = np.asarray(ca.Function("B", [xs, Fs], [ca.jacobian(out, Fs)])(np.zeros(NX), 0.0)).reshape(NX, 1)
    return scipy.linalg.solve_discrete_are(A, B, np.diag(weights), np.array([[fw]])), A, B


def build_mpc(conf: dict[str, Any], sc) -> MPCController:
    """Build the MPC from the plain dict of the ``controller`` node and a :class:`~fipwc_cli.sim.scenario.Scenario`.

    Missing keys take :data:`DEFAULTS` (``base`` defaults to ``nonlinear`` for ``name: mpc_hybrid``); bad values
    raise :class:`ControllerError` with a one-line message naming the value and the fix. The solver is built and
    tried once at x = 0 here, so options the library rejects fail now, with its message.
    """
    conf = dict(conf)
    kind = conf.get("name", "mpc")
    if kind not in ("mpc", "mpc_hybrid"):
        raise ControllerError(f"build_mpc needs controller.name 'mpc' or 'mpc_hybrid', got {kind!r}")
    extra = set(conf) - KEYS
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller {kind!r}; "
                              f"allowed: {sorted(KEYS - {'name'})}")
    c = {**DEFAULTS, **({"base": "nonlinear"} if kind == "mpc_hybrid" else {}), **conf}
    horizon = _int(c, "horizon")
    hold = _int(c, "hold")
    replan = _int(c, "replan")
    if horizon % hold:
        raise ControllerError(f"controller.horizon ({horizon} steps) must be a multiple of controller.hold "
                              f"({hold} steps); e.g. controller.horizon={max(hold, horizon // hold * hold)}")
    if replan > horizon:
        raise ControllerError(f"controller.replan ({replan} steps) must not exceed controller.horizon "
                              f"({horizon} steps): the plan would run out; lower replan or raise horizon")
    plant = c["plant"]
    if plant is True or plant == "True":  # YAML's unquoted `true` (a boolean, or the schema's string of it)
        plant = "true"
    if plant not in PLANTS:
        raise ControllerError(f"unknown plant input controller.plant={plant!r}; choose one of {list(PLANTS)} "
                              "(true is an oracle)")
    model = _choice(c, "model", MODELS)
    forecast = _choice(c, "forecast", FORECASTS)
    terminal = _choice(c, "terminal", TERMINALS)
    base = _choice(c, "base", BASES)
    if not isinstance(c["warm_start"], bool):
        raise ControllerError(f"controller.warm_start must be true or false, got {c['warm_start']!r}")
    lim = c["angle_limit"]
    if lim is not None and (isinstance(lim, bool) or not isinstance(lim, int | float) or not lim > 0
                            or not math.isfinite(lim)):
        raise ControllerError(f"controller.angle_limit must be a positive angle in rad or null, got {lim!r}; "
                              f"e.g. controller.angle_limit=3.0")
    aw = c["angle_weight"]
    if isinstance(aw, bool) or not isinstance(aw, int | float) or not (math.isfinite(aw) and aw >= 0):
        raise ControllerError(f"controller.angle_weight must be a non-negative number, got {aw!r}")
    drift = c["drift_handover"]
    if drift is not None and (isinstance(drift, bool) or not isinstance(drift, int | float) or not drift > 0
                              or not math.isfinite(drift)):
        raise ControllerError(f"controller.drift_handover must be a positive speed in m/s or null, got {drift!r}; "
                              "e.g. controller.drift_handover=0.05")
    dm = c["delta_max"]
    if dm is not None and (isinstance(dm, bool) or not isinstance(dm, int | float) or not dm > 0
                           or not math.isfinite(dm)):
        raise ControllerError(f"controller.delta_max must be a positive force in N or null, got {dm!r}")
    if dm is not None and base != "nonlinear":
        raise ControllerError("controller.delta_max bounds the correction on top of the nonlinear law: it needs "
                              "controller.base=nonlinear (controller=mpc_hybrid)")
    mst = c["max_solve_time"]
    if mst is not None and (isinstance(mst, bool) or not isinstance(mst, int | float) or not mst > 0):
        raise ControllerError(f"controller.max_solve_time must be a positive number of seconds or null, got {mst!r}")
    solver = c["solver"]
    ca = _casadi()
    if not isinstance(solver, str) or not ca.has_nlpsol(solver):
        raise ControllerError(f"controller.solver must be a CasADi NLP solver such as 'sqpmethod' or 'ipopt', "
                              f"got {solver!r}")
    so = c["solver_options"]
    if not isinstance(so, dict):
        raise ControllerError(f"controller.solver_options must be a mapping of solver options, got {so!r}")
    if plant == "true" and "oracle" not in str(c["label"] or "").lower():
        raise ControllerError("controller.plant=true is an oracle (it knows each run's drawn plant), so its label "
                              "must say so: use controller=mpc_oracle, or set controller.label to e.g. "
                              "'MPC (true plant, oracle)'")
    # the handover law
    law = handover_law(c["handover_params"])
    # the adaptive filter
    ad = c["adaptive"] or {}
    if not isinstance(ad, dict):
        raise ControllerError(f"controller.adaptive must be a mapping of controller=adaptive options, got {ad!r}")
    adaptive = None
    if plant == "adaptive":
        from fipwc_cli.controllers.adaptive import build_adaptive

        try:
            adaptive = build_adaptive({"name": "adaptive", **ad}, sc)
        except ControllerError as e:
            raise ControllerError(f"controller.adaptive: {e}") from None
    elif ad:
        raise ControllerError(f"controller.adaptive options are used only with controller.plant=adaptive, got "
                              f"{sorted(ad)} with plant={plant!r}")
    p = sc.plant
    pc = (float(p.m_t), float(p.m_b), float(p.m_c), float(p.L), float(p.g), float(m_phi_of(p)))
    nominal = np.array([p.nominal_of(nm) for nm in UNCERTAIN])
    weights, fw = np.asarray(sc.reward.weights, dtype=float), float(sc.reward.force_weight)
    a, cc, _, on = sc.disturbance.coefficients(sc.sim.dt)
    S = None
    if terminal == "lqr":
        xs, Fs, ths = ca.SX.sym("x", NX), ca.SX.sym("F"), ca.SX.sym("th", NP)
        stepf = ca.Function("s", [xs, Fs, ths], [_sym_step(ca, xs, Fs, ths, pc, float(sc.sim.dt))])
        S = _dare_nominal(stepf, nominal, weights, fw)[0]
    options = _merge_options(solver, so)
    try:
        problem = _Problem(pc=pc, dt=float(sc.sim.dt), weights=weights, fw=fw, horizon=horizon, hold=hold,
                           ou=(a, cc, on), forecast=forecast, F_max=sc.sim.F_max, model=model, terminal=terminal,
                           S=S, angle_limit=None if lim is None else float(lim), angle_weight=float(aw),
                           base_law=law if base == "nonlinear" else None, guess_law=law, solver=solver,
                           options=options, delta_max=None if dm is None else float(dm))
        p0 = np.r_[np.zeros(NX), nominal, np.zeros(NY), 0.0]
        ok, _, _, _, status, _ = problem.solve(p0, np.asarray(problem.guess(p0)).ravel(), None, None)
    except RuntimeError as e:
        raise ControllerError(f"controller.solver_options rejected by {solver}: {_one_line(e)}") from None
    if not ok and "option" in status.lower():
        raise ControllerError(f"controller.solver_options rejected by {solver}: {status}")
    label = c["label"] or kind
    return MPCController(problem=problem, plant=plant, nominal=nominal, sc=sc, law=law, replan=replan,
                         warm_start=c["warm_start"], max_solve_time=None if mst is None else float(mst),
                         adaptive=adaptive, drift=None if drift is None else float(drift), name=str(label))
