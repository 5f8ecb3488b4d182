r"""The clairvoyant bound's whole-episode optimal control problem on CasADi + IPOPT (:mod:`fipwc_cli.controllers.
clairvoyant` builds it once per controller and solves it once per run).

Units are SI throughout (m, rad, s, N); ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z.

**Problem.** For one run with true plant θ = (k1, k2, b1, b2, b3), start state x₀ and OU samples y_0 … y_{S−1}
(``sc.disturbance.paths``: the sample the engine adds after step k), over the S steps of the episode:

    max  Σ_{k=0}^{S−1} r_k,   r_k = −dt (Σᵢ wᵢ x_{k+1,i}² + w_F F_k²)          (the engine's reward, eq. 12)
    s.t. x_{k+1} = RK4(x_k, F_k; θ) + E y_k,   |F_k| ≤ F_max  (no bound with sim.F_max = null)

with ``E`` the selector of the rates (ż, φ̇, θ̇): exactly the engine's step (:mod:`fipwc_cli.transition`), RK4 being
the project's own :func:`~fipwc_cli.model.integrators.rk4_one` on CasADi symbols
(:func:`fipwc_cli.controllers.mpc_problem.sym_step`). IPOPT minimises the cost ``J = −Σ r_k``. The divergence rule
is not modelled (a plan that diverges is never kept: the replay scores it, :mod:`~fipwc_cli.controllers.clairvoyant`).

**Transcription.** Multiple shooting on every step: the decision vector is ``w = vec(W)``, ``W`` (7, S) with
column k = ``[F_k, x_{k+1}]``, so the inputs ``(x_k, F_k)`` of step k ≥ 1 are the contiguous entries 7k−6 … 7k of w;
the parameters are ``p = [x₀ (6), θ (5), vec(Y) (3S)]``, ``Y`` (3, S) with column k = y_k. The constraints are the
S·6 shooting gaps ``RK4(x_k, F_k; θ) + E y_k − x_{k+1} = 0``.

**Derivatives.** CasADi's automatic derivatives of a thousand mapped steps cost ~0.1 s per Hessian; here the
per-step functions are differentiated once on symbols (the step, its 6×7 Jacobian in ``(x, F)`` and the 7×7
Hessian of ``λᵀ step``) and the NLP's Jacobian and Hessian of the Lagrangian are gathered from their values at
every step (``ca.Function.map``). The Hessian is block diagonal: step k's block covers w's entries 7k−6 … 7k, the
objective adds a constant diagonal. With ``jit`` the three per-step functions are compiled to C once per controller
(the system C compiler; a few seconds), which makes an IPOPT iteration of a 1000-step problem ~20 ms.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fipwc_cli.controllers.mpc_problem import IPOPT_CODES, NO_CODE, NP, NX, NY, RATES, casadi, sym_step

NZ = NX + 1
"""Per step, the inputs ``z = (x, F)`` and the block ``[F, x⁺]`` of w: 7 numbers."""



@dataclass
class Solve:
    """One IPOPT solve: ``ok`` (IPOPT reported success and the plan is finite), the forces (S,) [N] (None when
    the solver raised), the NLP objective as a reward (−J), IPOPT's status name and code, iterations, seconds."""

    ok: bool
    forces: np.ndarray | None
    reward: float
    status: str
    code: int
    iterations: int
    seconds: float


def step_functions(ca, pc, dt: float):
    """The per-step functions on SX: ``clv_step(x, F, θ) → x⁺``, ``clv_jac(x, F, θ) → ∂x⁺/∂(x, F)`` (6×7, dense)
    and ``clv_hess(x, F, θ, λ) → ∇²_(x,F) λᵀx⁺`` (7×7, dense)."""
    xs, Fs, ths, lam = ca.SX.sym("x", NX), ca.SX.sym("F"), ca.SX.sym("th", NP), ca.SX.sym("lam", NX)
    s = sym_step(ca, xs, Fs, ths, pc, dt)
    z = ca.vertcat(xs, Fs)
    hess = ca.hessian(ca.dot(lam, s), z)[0]
    return (ca.Function("clv_step", [xs, Fs, ths], [s]),
            ca.Function("clv_jac", [xs, Fs, ths], [ca.densify(ca.jacobian(s, z))]),
            ca.Function("clv_hess", [xs, Fs, ths, lam], [ca.densify(hess)]))


def compiled(ca, funcs, flags=("-O2",)):
    """``funcs`` compiled to C in one library by the system C compiler (CasADi's ``shell`` importer), loaded as
    external functions; the temporary folder is removed once they are loaded. Raises RuntimeError if it fails."""
    d = Path(tempfile.mkdtemp(prefix="fipwc_clairvoyant_"))
    try:
        cg = ca.CodeGenerator("clv_steps.c")
        for f in funcs:
            cg.add(f)
        cg.generate(str(d) + "/")
        imp = ca.Importer(str(d / "clv_steps.c"), "shell", {"flags": list(flags), "directory": f"{d}/",
                                                             "cleanup": False})
        return tuple(ca.external(f.name(), imp) for f in funcs)
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _ccs(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """A CasADi sparsity from (row, col) pairs (no duplicates) and the permutation putting them in its order."""
    ca = casadi()
    perm = np.lexsort((rows, cols))
    colind = np.r_[0, np.cumsum(np.bincount(cols, minlength=ncol))]
    return ca.Sparsity(nrow, ncol, colind.tolist(), rows[perm].tolist()), perm


def jacobian_pattern(S: int):
    """The shooting gaps' Jacobian: (rows, cols, source) triplets, source indexing ``[vec(J) (42 S), −1]`` with
    J (6, 7 S) the per-step Jacobians side by side."""
    k, c, r = np.meshgrid(np.arange(S), np.arange(NZ), np.arange(NX), indexing="ij")
    k, c, r = k.ravel(), c.ravel(), r.ravel()
    keep = (k > 0) | (c == NX)  # step 0's x₀ is a parameter
    k, c, r = k[keep], c[keep], r[keep]
    rows = NX * k + r
    cols = np.where(c < NX, NZ * k - NX + c, NZ * k)
    src = NX * NZ * k + NX * c + r
    kk, rr = np.meshgrid(np.arange(S), np.arange(NX), indexing="ij")
    rows = np.r_[rows, (NX * kk + rr).ravel()]
    cols = np.r_[cols, (NZ * kk + 1 + rr).ravel()]  # −x_{k+1}
    src = np.r_[src, np.full(kk.size, NX * NZ * S)]
    return rows, cols, src


def hessian_pattern(S: int):
    """The upper triangle of the steps' Hessian blocks: (rows, cols, source), source indexing vec(H) of the
    per-step Hessians H (7, 7 S) side by side (z order (x, F) is w's order within a block)."""
    k, a, b = np.meshgrid(np.arange(S), np.arange(NZ), np.arange(NZ), indexing="ij")
    k, a, b = k.ravel(), a.ravel(), b.ravel()
    keep = (a <= b) & ((k > 0) | ((a == NX) & (b == NX)))
    k, a, b = k[keep], a[keep], b[keep]
    return NZ * k - NX + a, NZ * k - NX + b, NZ * NZ * k + NZ * b + a


class EpisodeOCP:
    """The whole-episode NLP of one scenario (module docstring), built once; :meth:`solve` per run."""

    def __init__(self, *, pc, dt: float, steps: int, weights, fw: float, F_max: float | None, options: dict,
                 jit: bool) -> None:
        ca = casadi()
        self.ca, self.S, self.dt, self.F_max = ca, int(steps), float(dt), F_max
        S = self.S
        step, jac, hess = funcs = step_functions(ca, pc, self.dt)
        if jit:  # the derivatives compiled; the step itself stays on symbols (IPOPT's set-up differentiates g)
            jac, hess = compiled(ca, funcs[1:])
        self.c = np.r_[fw, np.asarray(weights, dtype=float)]  # cost weights of the block [F, x⁺]
        w, p = ca.MX.sym("w", NZ * S), ca.MX.sym("p", NX + NP + NY * S)
        W = ca.reshape(w, NZ, S)
        U, X = W[0, :], W[1:, :]
        th, Y = p[NX:NX + NP], ca.reshape(p[NX + NP:], NY, S)
        Xp = ca.horzcat(p[:NX], X[:, :S - 1])
        TH = ca.repmat(th, 1, S)
        g = ca.vec(step.map(S)(Xp, U, TH) + ca.mtimes(ca.DM(RATES), Y) - X)
        cw = ca.DM(np.tile(self.c, S))
        f = self.dt * ca.dot(cw, w ** 2)
        opts = dict(options)
        opts["grad_f"] = ca.Function("clv_grad_f", [w, p], [f, 2 * self.dt * cw * w])
        rows, cols, src = jacobian_pattern(S)
        sp, perm = _ccs(NX * S, NZ * S, rows, cols)
        nz = ca.vertcat(ca.vec(jac.map(S)(Xp, U, TH)), -1)
        opts["jac_g"] = ca.Function("clv_jac_g", [w, p], [g, ca.MX(sp, nz[src[perm].tolist()])])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", NX * S)
        rows, cols, src = hessian_pattern(S)
        sp, perm = _ccs(NZ * S, NZ * S, rows, cols)
        Hs = ca.MX(sp, ca.vec(hess.map(S)(Xp, U, TH, ca.reshape(lam_g, NX, S)))[src[perm].tolist()])
        Hf = ca.diag(lam_f * 2 * self.dt * cw)
        opts["hess_lag"] = ca.Function("clv_hess_lag", [w, p, lam_f, lam_g], [Hs + Hf])
        self.nlp = {"x": w, "p": p, "f": f, "g": g}
        self.derivatives = {k: opts[k] for k in ("grad_f", "jac_g", "hess_lag")}  # (the tests compare them with AD)
        self.solver = ca.nlpsol("clairvoyant", "ipopt", self.nlp, opts)
        self.lbx = np.full(NZ * S, -np.inf)
        self.ubx = np.full(NZ * S, np.inf)
        if F_max is not None:
            self.lbx[::NZ] = -float(F_max)
            self.ubx[::NZ] = float(F_max)

    def parameters(self, x0: np.ndarray, theta: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``p`` from the start state (6,), the true plant (5,) [k1, k2, b1, b2, b3] and the OU path (S, 3)."""
        return np.r_[np.asarray(x0, dtype=float), np.asarray(theta, dtype=float), np.asarray(y, dtype=float).ravel()]

    def guess(self, forces: np.ndarray, states: np.ndarray) -> np.ndarray:
        """w from forces (S,) [N] and the states after each step (S, 6), e.g. a causal law's trajectory."""
        return np.c_[np.asarray(forces, dtype=float), np.asarray(states, dtype=float)].ravel()

    def solve(self, p: np.ndarray, w0: np.ndarray) -> Solve:
        """One solve from the guess ``w0``; an exception or a non-finite plan is a failure (never raised)."""
        t0 = time.perf_counter()
        try:
            r = self.solver(x0=w0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=0.0, ubg=0.0)
        except RuntimeError as e:
            msg = (str(e).strip().splitlines() or ["RuntimeError"])[-1]
            return Solve(False, None, float("nan"), msg, NO_CODE, 0, time.perf_counter() - t0)
        secs = time.perf_counter() - t0
        st = self.solver.stats()
        wv = np.asarray(r["x"], dtype=float).ravel()
        status = str(st.get("return_status", ""))
        ok = bool(st.get("success", False)) and bool(np.all(np.isfinite(wv)))
        return Solve(ok, wv[::NZ].copy(), -float(r["f"]), status, IPOPT_CODES.get(status, NO_CODE),
                     int(st.get("iter_count", 0)), secs)
