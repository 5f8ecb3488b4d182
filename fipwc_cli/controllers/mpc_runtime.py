r"""The MPC at run time (:class:`MPCController`): per-run plans, warm starts, the plant input, the hand-over to
the nonlinear law and the counts. The problem it solves is :class:`fipwc_cli.controllers.mpc_problem.MPCProblem`;
:func:`fipwc_cli.controllers.mpc.build_mpc` builds both.

Units are SI throughout (m, rad, s, N); ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z.

**Plant input** (``plant``): ``nominal`` parameters; ``adaptive``, the online estimate of
:mod:`fipwc_cli.controllers.adaptive`'s filter (that controller runs alongside, its own force unused and its
record of the applied force overwritten with this controller's, so its filter sees the true input); or ``true``,
each run's drawn plant (an **oracle**: its label must say so, and the engine must hand it the chunk's drawn plant
through :meth:`MPCController.bind_plant` before the chunk starts).

**Disturbance input.** The last OU sample ŷ is inferred from the rates of ``x_k − RK4(x_{k−1}, F_{k−1}; θ)`` (exact
with the true θ; ``plant: adaptive`` takes its filter's), and forecast ahead by the problem.

**Re-planning.** Every ``replan`` steps each live run's problem is solved; in between the plan's forces are applied
open loop. ``base: nonlinear`` (``controller=mpc_hybrid``) plans a correction δ on top of the nonlinear law instead:
F = law(x) + δ, with the law evaluated on every predicted step (and on every measured step when applied), so the law
keeps its posture feedback at every step and the MPC damps the swing and saves force around it.

**Handover.** A solve that fails (the solver's status, an exception, a non-finite plan) or that takes longer than
``max_solve_time`` seconds (wall clock; null: no limit, which keeps results reproducible bit for bit) hands the
steps up to the next re-plan to the nonlinear law (``handover_params``; null: conf/controller/nonlinear.yaml), and
is counted per run (:meth:`MPCController.run_stats`, ``solver_failures``): the failed run's plan is dropped, never
applied stale. A study never aborts on it. With ``drift_handover`` [m/s] set, a run whose inferred ż sample |ŷ_ż|
once exceeds it is handed to the nonlinear law for the rest of the episode (as ``controller=adaptive`` does): past
the links' critical drift no near-upright rest state exists, and the law's posture loses less there than the
short-horizon plan (docs/experiments/mpc_floor.md).

Each run is solved on its own, from its own warm start, so a run gives the same result in any chunk size.
"""

from __future__ import annotations

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.mpc_problem import IPOPT_CODES, NO_CODE, NP, NX, NY, MPCProblem
from fipwc_cli.controllers.nonlinear import NonlinearLaw
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import RATE_INDICES
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.transition import saturate

SLOW_CODE = -998
"""``solver_status`` of a solve handed to the law because it took longer than ``controller.max_solve_time``."""


class MPCController(Controller):
    """The MPC of the module docstring over a chunk of runs (per-run plans, warm starts and counts)."""

    def __init__(self, *, problem: MPCProblem, plant: str, nominal: np.ndarray, sc, law: NonlinearLaw, replan: int,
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
        self.iterations = np.zeros(n, dtype=np.int64)
        self.fail_code = np.zeros(n, dtype=np.int64)
        self.last_status: list[str] = [""] * n
        self._solve_log: list[float] = []
        if self.adaptive is not None:
            self.adaptive.reset(n)

    def run_stats(self) -> dict[str, np.ndarray]:
        """Per-run counts of the current chunk: ``solver_failures`` (solves handed to the law), ``solver_status``
        (the IPOPT return code of the run's last failed solve, :data:`SLOW_CODE` for one slower than
        ``max_solve_time``, :data:`~fipwc_cli.controllers.mpc_problem.NO_CODE` for an exception or a status without
        a code; 0 if none failed), ``solver_iterations`` (summed over its solves), ``solves``, ``drift_handover``
        (handed to the law for good), ``solve_time_s`` (total wall time of the solves) and ``solve_time_max_s``."""
        return {"solver_failures": self.failures.copy(), "solver_status": self.fail_code.copy(),
                "solver_iterations": self.iterations.copy(), "solves": self.solves.copy(),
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
        ok, wv, lg, lx, status, secs, its = pr.solve(p, w0, *(lam if lam is not None else (None, None)))
        self.solves[i] += 1
        self.iterations[i] += its
        self._solve_log.append(secs)
        self.solve_time[i] += secs
        self.solve_time_max[i] = max(self.solve_time_max[i], secs)
        code = IPOPT_CODES.get(status, NO_CODE)
        if self.max_solve_time is not None and secs > self.max_solve_time:
            ok, status, code = False, f"slower than controller.max_solve_time ({secs:.3f} s)", SLOW_CODE
        if self.force_failure:
            ok, status, code = False, "forced failure (test)", NO_CODE
        self.last_status[i] = status
        if not ok:
            self.failures[i] += 1
            self.fail_code[i] = code if code != 0 else NO_CODE  # "succeeded" with a non-finite plan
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
