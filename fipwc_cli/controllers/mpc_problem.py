r"""The MPC's prediction model and its nonlinear program on CasADi (:mod:`fipwc_cli.controllers.mpc` builds it,
:mod:`fipwc_cli.controllers.mpc_runtime` solves it every re-plan).

Units are SI throughout (m, rad, s, N); ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z.

**Prediction model.** The project's own RK4 step (:func:`fipwc_cli.model.integrators.rk4_one`, the one copy of
the physics) evaluated on CasADi ``SX`` symbols: its scalar-style functions only use arithmetic and ``np.sin``/
``np.cos``, which numpy hands to CasADi's ``sin``/``cos``, so no equation is written out here. As in the engine
(:mod:`fipwc_cli.transition`), each step is

    x_{j+1} = RK4(x_j, F_j; θ) + E ŷ_j,      ŷ_j = on·(a ŷ_{j−1} + c)   (``forecast: mean``)

with ``E`` the selector of (ż, φ̇, θ̇), ``(a, c, on)`` the OU coefficients of the scenario and ŷ_{−1} the last OU
sample, inferred from the last state change (``forecast: hold`` keeps it constant ahead, ``none`` predicts zero):
the forecast is added to the rate states *after* the predicted RK4 step, as the engine adds its sample
(:func:`advance`; tests/test_mpc.py compares the prediction with :func:`fipwc_cli.transition.step_scalar`).
``model: linear`` replaces the step by its Jacobian at x = 0, F = 0 (exact, by CasADi's AD of the same step); it
exists for the test that the MPC equals the LQR.

**Optimal control problem** (multiple shooting on the ``hold``-step intervals, solved by ``solver``, IPOPT or
CasADi's ``sqpmethod``; warm-started from the last plan shifted, or from a rollout of the nonlinear law,
:meth:`MPCProblem.guess`):

    min  Σ_{j=1}^{H} dt (Σᵢ wᵢ x_{j,i}² + w_F F_{j−1}²) + T(x_H)        (the paper's reward, sign flipped)
    s.t. the prediction model,  F piecewise constant over ``hold`` steps,  |F| ≤ F_max  (none if F_max is null)

with H = ``horizon`` steps. The terminal cost T is ``none``; ``lqr``, ``dt·x_Hᵀ(S − Q)x_H`` with S the discrete
Riccati solution of the nominal linearised step (Q = diag(w), R = w_F; :func:`dare_nominal`) — with it, the linear
model and no force limit, the first move equals the LQR's ``−K x`` for any horizon (tested); or ``rest``,
``t_rem·(w_z z_H² + w_φ φ_H² + w_θ θ_H²)`` with t_rem the episode time left after the horizon: the posture at the
end of the horizon is priced as if the pendulum lay there for the rest of the run (the raw reward on unwrapped
angles makes a beam resting at 3π cost about 90 per second). ``angle_limit`` [rad] adds the soft penalty
``angle_weight · Σ_j dt (max(0, |φ_j| − lim)² + max(0, |θ_j| − lim)²)`` against the links going over.

**Hybrid** (``base: nonlinear``): the decision variable is a correction δ on top of the nonlinear law,
F_j = law(x_j) + δ, with the law evaluated on every predicted step; δ = 0 (the law itself) is always feasible; with
a force limit, |law(x_j) + δ| ≤ F_max is a constraint on every predicted step, and ``delta_max`` bounds |δ|.

The decision vector is ``w = [U (n_c), vec(X) (6 n_c)]`` (n_c = horizon / hold forces, X the state at the end of each
interval), the parameter vector ``p = [x0 (6), θ (5), ŷ_{−1} (3), t_rem]``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from fipwc_cli.controllers.nonlinear import NonlinearLaw
from fipwc_cli.model.dynamics import RATE_INDICES
from fipwc_cli.model.integrators import rk4_one

NX = 6
NP = 5
NY = 3

RATES = np.zeros((NX, NY))
"""``E``: the selector of the rate states (ż, φ̇, θ̇) where the OU samples enter."""
for _ch, _r in enumerate(RATE_INDICES):
    RATES[_r, _ch] = 1.0


IPOPT_CODES = {
    "Solve_Succeeded": 0, "Solved_To_Acceptable_Level": 1, "Infeasible_Problem_Detected": 2,
    "Search_Direction_Becomes_Too_Small": 3, "Diverging_Iterates": 4, "User_Requested_Stop": 5,
    "Feasible_Point_Found": 6, "Maximum_Iterations_Exceeded": -1, "Restoration_Failed": -2,
    "Error_In_Step_Computation": -3, "Maximum_CpuTime_Exceeded": -4, "Maximum_WallTime_Exceeded": -5,
    "Not_Enough_Degrees_Of_Freedom": -10, "Invalid_Problem_Definition": -11, "Invalid_Option": -12,
    "Invalid_Number_Detected": -13, "Unrecoverable_Exception": -100, "NonIpopt_Exception_Thrown": -101,
    "Insufficient_Memory": -102, "Internal_Error": -199,
}
"""IPOPT's ApplicationReturnStatus codes by the name CasADi reports; anything else (an exception) is −999."""
NO_CODE = -999


def casadi():
    import casadi as ca

    return ca


def sym_step(ca, x, F, th, pc, dt):
    """The project's RK4 step on CasADi symbols (x (6,1), F scalar, th (5,1)); returns a (6,1) SX."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # casadi's note on numpy ufuncs called on its symbols
        s = rk4_one(x[0], x[1], x[2], x[3], x[4], x[5], F, th[0], th[1], th[2], th[3], th[4], *pc, dt)
    return ca.vertcat(*s)


def sym_law(law: NonlinearLaw, x):
    """The nonlinear law on a (6,1) SX state (the same numpy code, on an object array)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return law(np.array([[x[i] for i in range(NX)]], dtype=object))[0]


def sym_saturate(ca, u, F_max: float):
    """:func:`fipwc_cli.transition.saturate_scalar`'s rule on a CasADi symbol: the lower bound first, then the upper."""
    return ca.fmin(ca.fmax(u, -F_max), F_max)


def step_function(ca, pc, dt: float, model: str):
    """The prediction model's step as ``step(x (6), F, θ (5)) → x⁺ (6)``: the RK4 step, or (``model: linear``) its
    Jacobian at x = 0, F = 0."""
    xs, Fs, ths = ca.SX.sym("x", NX), ca.SX.sym("F"), ca.SX.sym("th", NP)
    stepx = sym_step(ca, xs, Fs, ths, pc, dt)
    if model == "linear":
        Aj = ca.substitute(ca.jacobian(stepx, xs), ca.vertcat(xs, Fs), ca.DM.zeros(NX + 1))
        Bj = ca.substitute(ca.jacobian(stepx, Fs), ca.vertcat(xs, Fs), ca.DM.zeros(NX + 1))
        stepx = ca.mtimes(Aj, xs) + Bj * Fs
    return ca.Function("step", [xs, Fs, ths], [stepx])


def forecast_next(y, ou, forecast: str):
    """ŷ_j from ŷ_{j−1}: ``mean`` ``on·(a ŷ + c)``, ``hold`` ŷ, ``none`` 0 (``ou = (a, c, on)``, each (3,))."""
    a, c, on = ou
    if forecast == "mean":
        return on * (a * y + c)
    if forecast == "none":
        return 0 * y
    return y


def advance(ca, step, x, F, th, y):
    """One predicted step, the engine's rule: ``x_{j+1} = RK4(x_j, F_j; θ) + E ŷ_j`` (the forecast after the step)."""
    return step(x, F, th) + ca.mtimes(ca.DM(RATES), y)


def dare_nominal(step_fn, nominal, weights, fw):
    """S of the discrete Riccati equation of the nominal linearised RK4 step (Q = diag(w), R = w_F), with A, B."""
    import scipy.linalg

    ca = casadi()
    xs, Fs = ca.SX.sym("x", NX), ca.SX.sym("F")
    out = step_fn(xs, Fs, ca.DM(nominal))
    A = np.asarray(ca.Function("A", [xs, Fs], [ca.jacobian(out, xs)])(np.zeros(NX), 0.0))
    B = np.asarray(ca.Function("B", [xs, Fs], [ca.jacobian(out, Fs)])(np.zeros(NX), 0.0)).reshape(NX, 1)
    return scipy.linalg.solve_discrete_are(A, B, np.diag(weights), np.array([[fw]])), A, B


class MPCProblem:
    """The NLP of one configuration (module docstring), built once: parameters ``[x0 (6), θ (5), y (3), t_rem]``."""

    def __init__(self, *, pc, dt, weights, fw, horizon, hold, ou, forecast, F_max, model, terminal, S, angle_limit,
                 angle_weight, base_law: NonlinearLaw | None, guess_law: NonlinearLaw, solver, options,
                 delta_max: float | None = None, jit: bool = False):
        ca = casadi()
        self.ca = ca
        self.hold, self.nc, self.horizon = hold, horizon // hold, horizon
        self.hybrid = base_law is not None
        self.base_law, self.guess_law = base_law, guess_law
        self.ou = tuple(np.asarray(v, dtype=float) for v in ou)
        self.forecast, self.F_max = forecast, F_max
        self.dt, self.w, self.fw = dt, np.asarray(weights, dtype=float), fw
        self.angle_limit, self.angle_weight = angle_limit, angle_weight
        self.step = step_function(ca, pc, dt, model)
        self._prediction = None
        P = ca.SX.sym("P", NX + NP + NY + 1)
        self.nv = self.nc + NX * self.nc
        self.staged = solver == "fatrop"  # fatrop's structure detection needs the stage order (_staged_nlp)
        nlp, lbg, ubg, eq = (self._staged_nlp if self.staged else self._nlp)(P, terminal, S)
        if self.staged:
            options = {"structure_detection": "auto", "equality": eq, **options}
        self.compiled = False  # jit: whether this build ran the C compiler (false: the cache had the library)
        if jit:
            from fipwc_cli.controllers.mpc_jit import compiled_solver

            self.solver, self.compiled = compiled_solver(ca, "mpc", solver, nlp, options)
        else:
            self.solver = ca.nlpsol("mpc", solver, nlp, options)
        self.guess = ca.Function("guess", [P], [self._guess(P)])
        self._bounds(delta_max)
        if self.staged:  # the same bounds in the stage order; x0 is free there (fixed by its constraint)
            self.lbx_s = self._to_stage(self.lbx, np.full(NX, -np.inf))
            self.ubx_s = self._to_stage(self.ubx, np.full(NX, np.inf))
        self.lbg = np.asarray(lbg, dtype=float)
        self.ubg = np.asarray(ubg, dtype=float)
        self.ng = len(lbg)

    # -- the transcription ---------------------------------------------------------------------------------
    def _nlp(self, P, terminal, S):
        """The NLP in the runtime's order, ``w = [U, vec(X)]``; per interval the force limits of its steps
        (hybrid with F_max), then its shooting gap: ``(nlp, lbg, ubg, equality)``."""
        ca, F_max = self.ca, self.F_max
        U, X = ca.SX.sym("U", self.nc), ca.SX.sym("X", NX, self.nc)
        J, g, lbg, ubg = 0, [], [], []
        for i, interval in enumerate(self._intervals(P, U, X)):
            for xi, F in interval:
                if self.hybrid and F_max is not None:  # |law(x_j) + δ| ≤ F_max on every predicted step
                    g.append(F)
                    lbg.append(-F_max)
                    ubg.append(F_max)
                J = self._add_stage_cost(J, xi, F)
            g.append(interval[-1][0] - X[:, i])  # the shooting gap
            lbg += [0.0] * NX
            ubg += [0.0] * NX
        J = self._add_terminal_cost(J, terminal, S, X[:, self.nc - 1], P[-1])
        nlp = {"x": ca.vertcat(U, ca.vec(X)), "p": P, "f": J, "g": ca.vertcat(*g)}
        return nlp, lbg, ubg, [lo == hi for lo, hi in zip(lbg, ubg, strict=True)]

    def _staged_nlp(self, P, terminal, S):
        """The same NLP in the stage order of fatrop's ``structure_detection: auto``: ``v = [x0, u0, x1, u1, ...,
        x_nc]`` with x0 a variable; per stage its gap ``x_{i+1} − end`` first, then (stage 0) ``x0 − P[:6] = 0``,
        then the stage's force limits; the cost summed in the same order."""
        ca, F_max, nc = self.ca, self.F_max, self.nc
        x0, U, X = ca.SX.sym("x0", NX), ca.SX.sym("U", nc), ca.SX.sym("X", NX, nc)
        J, g, lbg, ubg = 0, [], [], []
        for i, interval in enumerate(self._intervals(ca.vertcat(x0, P[NX:]), U, X)):
            g.append(X[:, i] - interval[-1][0])
            if i == 0:
                g.append(x0 - P[:NX])
            lbg += [0.0] * (NX * (2 if i == 0 else 1))
            for xi, F in interval:
                if self.hybrid and F_max is not None:
                    g.append(F)
                    lbg.append(-F_max)
                J = self._add_stage_cost(J, xi, F)
        ubg = [0.0 if lo == 0.0 else F_max for lo in lbg]
        J = self._add_terminal_cost(J, terminal, S, X[:, nc - 1], P[-1])
        v = ca.vertcat(x0, *[ca.vertcat(U[i], X[:, i]) for i in range(nc)])
        self._iu = NX + (NX + 1) * np.arange(nc)
        self._ix = (self._iu[:, None] + 1 + np.arange(NX)).ravel()
        return {"x": v, "p": P, "f": J, "g": ca.vertcat(*g)}, lbg, ubg, [lo == 0.0 for lo in lbg]

    def _to_stage(self, w: np.ndarray, x0: np.ndarray) -> np.ndarray:
        """``w = [U, vec(X)]`` (and x0) in the stage order of :meth:`_staged_nlp`."""
        v = np.empty(NX + self.nv)
        v[:NX], v[self._iu], v[self._ix] = x0, w[:self.nc], w[self.nc:]
        return v

    def _intervals(self, P, U, X=None):
        """The predicted steps from ``x0 = P[:6]`` under the forces ``U``: per interval, a list of ``(x_{j+1}, F_j)``.

        With ``X`` (multiple shooting) interval i > 0 starts from ``X[:, i−1]``; without, from the previous
        interval's end (single shooting: the prediction itself)."""
        ca = self.ca
        xc, th, yk = P[:NX], P[NX:NX + NP], P[NX + NP:NX + NP + NY]
        out = []
        for i in range(self.nc):
            xi, interval = xc, []
            for _ in range(self.hold):
                yk = forecast_next(yk, self.ou, self.forecast)
                F = sym_law(self.base_law, xi) + U[i] if self.hybrid else U[i]
                xi = advance(ca, self.step, xi, F, th, yk)
                interval.append((xi, F))
            out.append(interval)
            xc = xi if X is None else X[:, i]
        return out

    def _add_stage_cost(self, J, xi, F):
        """``J`` plus step j's ``dt (Σᵢ wᵢ xᵢ² + w_F F²)`` and soft angle penalty (module docstring), in that order."""
        ca, dt = self.ca, self.dt
        J += dt * (ca.dot(ca.DM(self.w), xi ** 2) + self.fw * F ** 2)
        if self.angle_limit is not None:
            for ang in (xi[2], xi[4]):
                J += dt * self.angle_weight * ca.fmax(0, ca.fabs(ang) - self.angle_limit) ** 2
        return J

    def _add_terminal_cost(self, J, terminal: str, S, xN, trem):
        """``J`` plus T(x_H): the Riccati cost-to-go (``lqr``) or the end posture for the time left (``rest``);
        ``none`` adds nothing."""
        ca, w = self.ca, self.w
        if terminal == "lqr":
            J += self.dt * ca.bilin(ca.DM(S - np.diag(w)), xN, xN)
        elif terminal == "rest":
            J += trem * (w[0] * xN[0] ** 2 + w[2] * xN[2] ** 2 + w[4] * xN[4] ** 2)
        return J

    def _guess(self, P):
        """The initial guess ``w``: the law rolled out on the prediction model (hybrid: the law itself, δ = 0;
        otherwise the law at each interval's start, held), saturated at F_max."""
        ca = self.ca
        gx, th, gy = P[:NX], P[NX:NX + NP], P[NX + NP:NX + NP + NY]
        gU, gX = [], []
        for _ in range(self.nc):
            gstart = gx
            for _ in range(self.hold):
                gy = forecast_next(gy, self.ou, self.forecast)
                gF = sym_law(self.base_law, gx) if self.hybrid else sym_law(self.guess_law, gstart)
                if self.F_max is not None:
                    gF = sym_saturate(ca, gF, self.F_max)
                gx = advance(ca, self.step, gx, gF, th, gy)
            gU.append(0 * gF if self.hybrid else gF)
            gX.append(gx)
        return ca.vertcat(ca.vertcat(*gU), ca.vec(ca.horzcat(*gX)))

    def _bounds(self, delta_max: float | None) -> None:
        """Bounds on w: |F| ≤ F_max on the forces (plain), |δ| ≤ delta_max on the corrections (hybrid)."""
        nc = self.nc
        self.lbx = np.full(self.nv, -np.inf)
        self.ubx = np.full(self.nv, np.inf)
        if self.F_max is not None and not self.hybrid:
            self.lbx[:nc] = -self.F_max
            self.ubx[:nc] = self.F_max
        if self.hybrid and delta_max is not None:
            self.lbx[:nc] = -delta_max
            self.ubx[:nc] = delta_max

    def prediction(self):
        """The predicted trajectory as a CasADi function ``predict(p, U (n_c)) → (6, horizon)``: column j is
        x_{j+1} (the transcription's own steps, single-shooting)."""
        if self._prediction is None:
            ca = self.ca
            P, U = ca.SX.sym("P", NX + NP + NY + 1), ca.SX.sym("U", self.nc)
            xs = [xi for interval in self._intervals(P, U) for xi, _ in interval]
            self._prediction = ca.Function("predict", [P, U], [ca.horzcat(*xs)])
        return self._prediction

    # -- solving -------------------------------------------------------------------------------------------
    def solve(self, p: np.ndarray, w0: np.ndarray, lam_g: np.ndarray | None, lam_x: np.ndarray | None):
        """One solve: ``(ok, w, lam_g, lam_x, status, seconds, iterations)``; exceptions count as failures."""
        args = {"x0": w0, "p": p, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if self.staged:
            args.update(x0=self._to_stage(w0, p[:NX]), lbx=self.lbx_s, ubx=self.ubx_s)
        if lam_g is not None:
            args["lam_g0"] = lam_g
            args["lam_x0"] = lam_x
        t0 = time.perf_counter()
        try:
            r = self.solver(**args)
        except RuntimeError as e:
            return False, None, None, None, str(e).strip().splitlines()[-1], time.perf_counter() - t0, 0
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        wv = np.asarray(r["x"]).ravel()
        if self.staged:
            wv = np.r_[wv[self._iu], wv[self._ix]]
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(wv)))
        return ok, wv, np.asarray(r["lam_g"]).ravel(), np.asarray(r["lam_x"]).ravel(), str(
            st.get("return_status", "")), dt, int(st.get("iter_count", 0) or 0)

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
