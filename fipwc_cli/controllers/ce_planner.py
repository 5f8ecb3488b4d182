r"""A causal planner for the d_ż drift: shrinking-horizon certainty-equivalent iLQR (``controller=ce_ilqr``).

State ``x = [z, ż, φ, φ̇, θ, θ̇]`` (m, m/s, rad, rad/s, rad, rad/s), ``F`` the cart force [N], positive towards +z.

**Plan.** Every ``replan`` steps, per run, from the measured state x_k, minimise the rest of the episode's cost
``Σ_{j≥k} dt (Σ_i w_i x_{j+1,i}² + f_w F_j²)`` (the reward's own weights, raw angles, post-disturbance states) over
|F_j| ≤ F_max, to the episode's end (``horizon: null``) or over ``horizon`` steps, on the engine's own step with the
plant estimate θ̂ and the disturbance held at its present estimate: ż's sample at the drift observer's ŷ [m/s]
(:class:`fipwc_cli.controllers.drift_law.DriftLaw`'s momentum filter), φ̇'s and θ̇'s at 0 (their OU processes
revert within 0.1 s). This is certainty equivalence: the drift's future increments, which no causal controller
knows, are replaced by their mean, 0. The clairvoyant bound (``controller=clairvoyant``) solves the same problem
with the true plant and the whole disturbance path.

**Solver.** iLQR (:mod:`fipwc_cli.controllers.ilqr`). Warm starts: the previous plan, shifted and re-rolled from
x_k with its own gains, or the nonlinear law's run on the model (at step 0, and whenever its cost is lower), which
then gets ``fresh_iterations`` instead of ``iterations``. Between re-plans the plan's time-varying feedback acts:
``F = clip(F̄_j + K_j (x_j − x̄_j))``.

**Plant estimate** (``plant``): ``adaptive``, the adaptive law's iterated EKF over (k1, k2, b1, b2, b3)
(:mod:`fipwc_cli.controllers.adaptive`, its defaults; fed the force applied): causal. Each estimate is clipped to
``m_j + n σ_j`` (``estimate_sigmas`` = n; the prior's folded-normal mean m_j and std σ_j, as the filter starts from):
with d_ż the filter, designed without it, sometimes runs away (k1 estimated at 900 N/m where the prior's 4σ bound is
about 6), and a plan on such a model spins the links. So each re-plan takes, per run, whichever of the (clipped)
estimate and the prior mean m has predicted the measured link rates better lately: both models predict every step
from the last state and force, and each keeps ``E ← λ E + |φ̇ − φ̇̂|² + |θ̇ − θ̇̂|²`` (λ = ``error_memory``, per step).
Once even the better E exceeds ``model_error_max`` [(rad/s)²], neither model describes the run and the drift law
takes it for good (its force is computed every step anyway, for its observer). The noise floor is far below: the
φ̇, θ̇ OU samples (stationary std (1°/s)/√(2κ) = 0.0039 rad/s) alone give E ≈ 2 · 1.5e-5 / (1 − λ) = 6e-4 with a
correct model; on tuning seed 1003 correct models gave 5e-4 to 2e-3 and a run-away one 10²–10³; a correct model
under saturated forces on a low-friction cart reached 6e-3. The threshold, 1, lies between, and the handover is
latched: a handover and back, at a threshold of 0.01, spun the links of a run whose model was right (seed 0,
run 46: the planner and the drift law fought over the posture).
``true``, the run's drawn plant: an oracle, whose label must say so.

**Fallback.** A re-plan whose warm starts both leave the model's range (a non-finite cost) leaves the run without a
plan until the next re-plan: the nonlinear law acts, and the run counts one ``solver_failures``.

A step is :meth:`CEPlanner.observe` (the observers and the handover) then :meth:`CEPlanner.plan_force` (the plan's
force): a controller that replaces the planning with something else (``docs/experiments/distil_ce.py``'s student)
calls the first and keeps the planner's observers, model choice (:meth:`CEPlanner.model`) and guard.

Per-run counts (:meth:`CEPlanner.run_stats`): ``solver_failures``, ``solver_iterations`` (accepted iLQR iterations,
all re-plans), ``solve_time_s`` (wall clock of the planning), ``replans``, ``fresh_starts``, ``prior_plans`` (re-plans
on the prior mean) and ``law_steps`` (steps the drift law acted). Every run is planned on its own (fixed-order loops,
no BLAS), so run i gives the same bits in any chunk.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.ilqr import improve, law_rollout, plan_cost, track
from fipwc_cli.controllers.nonlinear import handover_law
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.transition import saturate
from fipwc_cli.validators import integer, number, plant_input

PLANTS = ("adaptive", "true")


@dataclass
class CEPlannerConf:
    """The ``controller=ce_ilqr`` node's keys, types and defaults (values checked by :func:`build`)."""

    name: str = "ce_ilqr"
    label: str | None = None
    plant: str = "adaptive"      # adaptive | true (an oracle)
    replan: int = 10             # steps between re-plans (≥ 1)
    horizon: int | None = None   # steps planned ahead (≥ 1); null: to the episode's end
    iterations: int = 3          # iLQR iterations per re-plan from the previous plan (≥ 1)
    fresh_iterations: int = 10   # from the law's run on the model (≥ 1)
    estimate_sigmas: float | None = 4.0  # plant=adaptive: clip each estimate at the prior's mean + this many stds
    error_memory: float = 0.95   # plant=adaptive: per-step decay of the models' prediction errors, in [0, 1)
    model_error_max: float | None = 1.0  # plant=adaptive: (rad/s)²; above it the drift law takes the run; null: never


class CEPlanner(Controller):
    """Shrinking-horizon certainty-equivalent iLQR (module docstring)."""

    kind = "ce_ilqr"  # the controller.name, in errors

    def __init__(self, sc, observer, adaptive, plant: str, replan: int, horizon: int | None, iterations: int,
                 fresh_iterations: int, estimate_sigmas: float | None = 4.0, error_memory: float = 0.95,
                 model_error_max: float | None = 1.0, name: str = "ce_ilqr") -> None:
        self.sc, self.obs, self.ad, self.plant = sc, observer, adaptive, plant
        self.cap = None if adaptive is None or estimate_sigmas is None else (
            np.asarray(adaptive.mean, dtype=float) + float(estimate_sigmas) * np.asarray(adaptive.sd, dtype=float))
        self.prior = None if adaptive is None else np.asarray(adaptive.mean, dtype=float)
        self.memory = float(error_memory)
        self.emax = None if adaptive is None or model_error_max is None else float(model_error_max)
        self.replan, self.horizon = int(replan), horizon
        self.iterations, self.fresh_iterations = int(iterations), int(fresh_iterations)
        self.name = name
        self.w = np.ascontiguousarray(sc.reward.weights, dtype=np.float64)
        self.fw = float(sc.reward.force_weight)
        self.Fmax = float(sc.sim.F_max) if sc.sim.F_max is not None else np.inf
        self.pc = plant_constants(sc.plant, sc.sim.dt)
        self.S = int(sc.sim.steps)
        self.fallback = handover_law(None)  # the shipped nonlinear law: where there is no plan, and the warm start
        self.law = np.ascontiguousarray(self.fallback.params, dtype=np.float64)  # its coefficients, for ilqr
        self.p = None
        self.reset(0)

    def bind_plant(self, p) -> None:
        """The chunk's drawn plant: used only by the oracle (``plant: true``)."""
        self.p = p
        self.obs.bind_plant(p)
        if self.ad is not None:
            self.ad.bind_plant(p)

    def reset(self, n: int) -> None:
        """Fresh observers and no plan (the first call plans from the law's run)."""
        self.n, self.k = n, 0
        self.obs.reset(n)
        if self.ad is not None:
            self.ad.reset(n)
        self.new_plans(n)
        self.err = np.zeros((n, 2))  # prediction errors of the estimate's model and the prior mean's
        self.handed = np.zeros(n, dtype=bool)  # the drift law has the run for good
        self.xprev: np.ndarray | None = None
        self.Fprev = np.zeros(n)
        counts = ("solver_failures", "solver_iterations", "replans", "fresh_starts", "prior_plans", "law_steps")
        self.stats = {**{c: np.zeros(n, dtype=np.int64) for c in counts}, "solve_time_s": np.zeros(n)}

    def new_plans(self, n: int) -> None:
        """No plan for ``n`` runs (the plan arrays: 2 · n · steps · 6 floats, 288 MB for a chunk of 1,000 runs of
        3,000 steps); a subclass that never plans (:mod:`fipwc_cli.controllers.ce_student`) allocates none."""
        self.U = np.zeros((n, self.S))
        self.X = np.zeros((n, self.S + 1, 6))
        self.K = np.zeros((n, self.S, 6))
        self.end = np.zeros(n, dtype=np.int64)  # the plan covers steps [k0, end)

    def model(self) -> np.ndarray:
        """(n, 5) the plant a re-plan now uses, in UNCERTAIN order: the drawn plant (``plant: true``), else per run
        the clipped estimate or the prior mean, whichever has predicted the link rates better lately."""
        if self.plant == "true":
            if self.p is None:
                raise ControllerError("controller=ce_ilqr with plant=true (an oracle) needs the chunk's drawn plant: "
                                      "call bind_plant(p) before the chunk (the engine does)")
            return np.stack([np.broadcast_to(np.asarray(getattr(self.p, nm), dtype=float), (self.n,))
                             for nm in UNCERTAIN], -1)
        return np.where(self._prior_better()[:, None], self.prior[None, :], self._estimate())

    def _prior_better(self) -> np.ndarray:
        return self.err[:, 1] < self.err[:, 0]

    def _theta(self) -> np.ndarray:
        """:meth:`model`, counting the re-plans on the prior mean."""
        if self.plant != "true":
            self.stats["prior_plans"] += self._prior_better()
        return self.model()

    def _estimate(self) -> np.ndarray:
        """The filter's estimates (n, 5), clipped at the prior's mean + ``estimate_sigmas`` stds."""
        est = self.ad.estimates()
        th = np.stack([est[nm][0] for nm in UNCERTAIN], -1)
        return th if self.cap is None else np.minimum(th, self.cap)

    def _score_models(self, x: np.ndarray) -> None:
        """Both models' one-step prediction of the link rates from the last state and force (module docstring)."""
        dt = float(self.sc.sim.dt)
        for c, th in enumerate((self._estimate(), np.broadcast_to(self.prior, (self.n, 5)))):
            p = self.sc.plant.replace(**{nm: np.ascontiguousarray(th[:, j]) for j, nm in enumerate(UNCERTAIN)})
            e = x[:, [3, 5]] - rk4_step(self.xprev, self.Fprev, p, dt)[:, [3, 5]]
            err = np.where(np.isfinite(e), e, 1e6)
            self.err[:, c] = self.memory * self.err[:, c] + (err ** 2).sum(1)

    def _replan(self, x: np.ndarray) -> None:
        k, S = self.k, self.S
        H = S - k if self.horizon is None else min(int(self.horizon), S - k)
        th = np.ascontiguousarray(self._theta(), dtype=np.float64)
        dt = float(self.sc.sim.dt)
        for i in range(self.n):
            t0 = time.perf_counter()
            y = np.array([float(self.obs.y[i]), 0.0, 0.0])
            xi = np.ascontiguousarray(x[i], dtype=np.float64)
            U, X, K = np.empty(H), np.empty((H + 1, 6)), np.zeros((H, 6))
            law_rollout(xi, self.law, th[i], self.pc, y, self.Fmax, U, X)
            J = plan_cost(U, X, self.w, self.fw, dt)
            its = self.fresh_iterations
            have = min(int(self.end[i]), k + H) - k  # steps of the previous plan still ahead
            if have > 0:
                Up, Xp = self.U[i, k:k + have].copy(), self.X[i, k:k + have + 1].copy()
                Kp = self.K[i, k:k + have].copy()
                track(xi, Up, Xp, Kp, th[i], self.pc, y, self.Fmax)
                if have < H:  # a capped horizon: the law's run on the model continues the old plan
                    Ut, Xt = np.empty(H - have), np.empty((H - have + 1, 6))
                    law_rollout(Xp[-1].copy(), self.law, th[i], self.pc, y, self.Fmax, Ut, Xt)
                    Up, Xp = np.r_[Up, Ut], np.r_[Xp, Xt[1:]]
                    Kp = np.r_[Kp, np.zeros((H - have, 6))]
                Jp = plan_cost(Up, Xp, self.w, self.fw, dt)
                if np.isfinite(Jp) and (Jp <= J or not np.isfinite(J)):
                    U, X, K, its, J = Up, Xp, Kp, self.iterations, Jp
            if its == self.fresh_iterations:
                self.stats["fresh_starts"][i] += 1
            if np.isfinite(J):
                J, done = improve(xi, U, X, K, th[i], self.pc, y, self.w, self.fw, self.Fmax, its)
            if not (np.isfinite(J) and np.all(np.isfinite(U)) and np.all(np.isfinite(K))
                    and np.all(np.isfinite(X[:-1]))):
                # Both warm starts left the model's range (a model run that diverged, e.g. on a wild estimate):
                # no plan; the nonlinear law acts until the next re-plan, and the run counts a solver failure.
                U, X, K, done = np.full(H, np.nan), np.zeros((H + 1, 6)), np.zeros((H, 6)), 0
                self.stats["solver_failures"][i] += 1
            self.U[i, k:k + H], self.X[i, k:k + H + 1], self.K[i, k:k + H] = U, X, K
            self.end[i] = k + H
            self.stats["solver_iterations"][i] += done
            self.stats["replans"][i] += 1
            self.stats["solve_time_s"][i] += time.perf_counter() - t0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = self.states(x)
        u = self.plan_force(x, self.observe(x))
        self.applied(u)
        self.k += 1
        return u

    def states(self, x: np.ndarray) -> np.ndarray:
        """``x`` as float (n, 6), checked against the chunk this controller was reset for."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n, 6) or self.k >= self.S:
            raise ValueError(f"{self.kind} was reset for {self.n} runs of {self.S} steps but got states of shape "
                             f"{x.shape} at step {self.k}; call reset(n) first")
        return x

    def observe(self, x: np.ndarray) -> np.ndarray:
        """Step ``x`` (n, 6) into the observers (the drift law's ŷ, β̂; the filter's θ̂ and both models' prediction
        errors) and latch the handover; returns the drift law's force now [N]."""
        u_law = np.asarray(self.obs(x), dtype=float)  # the drift law: its observer's ŷ, and its force
        if self.ad is not None:
            self.ad(x)  # the filter's θ̂ after this state
            if self.xprev is not None:
                self._score_models(x)
            self.xprev = x.copy()
        if self.emax is not None:
            self.handed |= self.err.min(1) > self.emax  # neither model predicts this run (module docstring)
        return u_law

    def plan_force(self, x: np.ndarray, u_law: np.ndarray) -> np.ndarray:
        """The planner's force at step ``k`` [N] (after :meth:`observe`): re-plan if due, then the plan's
        ``F̄_k + K_k (x − x̄_k)``, the nonlinear law where there is no plan, ``u_law`` on the handed-over runs,
        clipped at ±F_max."""
        k = self.k
        if k % self.replan == 0 or np.any(self.end <= k):
            self._replan(x)
        dx = x - self.X[:, k]
        u = self.U[:, k] + np.einsum("ij,ij->i", self.K[:, k], dx)
        lost = ~np.isfinite(u)  # no plan (a failed re-plan), or a state far outside the plan's
        if lost.any():
            u[lost] = self.fallback(x[lost])
        if self.emax is not None:
            u[self.handed] = u_law[self.handed]
            self.stats["law_steps"] += self.handed
        return np.clip(u, -self.Fmax, self.Fmax)

    def applied(self, u: np.ndarray) -> None:
        """The observers take the force really requested (a caller adding to this planner's force)."""
        self.Fprev = saturate(np.asarray(u, dtype=float), None if np.isinf(self.Fmax) else self.Fmax)
        self.obs.applied(u)
        if self.ad is not None:
            self.ad.applied(u)

    def run_stats(self) -> dict[str, np.ndarray]:
        """Per-run counts of the chunk (module docstring)."""
        return {k: v.copy() for k, v in self.stats.items()}

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return self.ad.estimates() if self.ad is not None else {}


def build(conf: dict[str, Any], sc) -> CEPlanner:
    """Build the planner from the plain dict of the ``controller`` node and scenario ``sc`` (one-line errors)."""
    c = {**CEPlannerConf().__dict__, **conf}
    plant = plant_input(c["plant"], c["label"], PLANTS, oracle_label="CE iLQR (true plant, oracle)")
    replan = integer(c["replan"], "replan", example=10)
    horizon = None if c["horizon"] is None else integer(c["horizon"], "horizon", example=300, unit="steps")
    its = integer(c["iterations"], "iterations", example=3)
    fresh = integer(c["fresh_iterations"], "fresh_iterations", example=10)
    sig = number(c["estimate_sigmas"], "estimate_sigmas", positive=True, allow_none=True, example=4.0)
    mem = number(c["error_memory"], "error_memory", nonneg=True, example=0.95)
    emax = number(c["model_error_max"], "model_error_max", positive=True, allow_none=True, example=1.0)
    if not mem < 1.0:
        raise ControllerError(f"controller.error_memory must be in [0, 1), got {mem!r}; "
                              "e.g. controller.error_memory=0.95")
    obs, ad = observers(sc, plant)
    return CEPlanner(sc, obs, ad, plant, replan, horizon, its, fresh, sig, mem, emax,
                     name=str(c["label"] or "ce_ilqr"))


def observers(sc, plant: str = "adaptive"):
    """The planner's observers for scenario ``sc``: the drift law (its shipped preset; ŷ, β̂ and the handover's
    force) and, for ``plant: adaptive``, the adaptive law's filter (its shipped preset; None for ``true``)."""
    from fipwc_cli.controllers import drift_law
    from fipwc_cli.controllers.adaptive import build_adaptive
    from fipwc_cli.paths import controller_preset

    obs = drift_law.build(controller_preset("drift_law"), sc)
    return obs, (build_adaptive(controller_preset("adaptive"), sc) if plant == "adaptive" else None)
