r"""The clairvoyant bound (``controller=clairvoyant``): per run, the whole-episode optimum for a controller that knows
the run's TRUE plant and its ENTIRE disturbance path — an **oracle**, an upper bound on any controller's reward on
that run (a local optimum of a nonconvex problem: a bound that IPOPT found, not a certificate), never a deployable
law. Its label must say so.

Units are SI throughout (m, rad, s, N); ``x = [z, ż, φ, φ̇, θ, θ̇]``; ``F`` is the cart force, positive towards +z.

**Inputs.** The engine (:func:`fipwc_cli.sim.batch.rollout`) hands every chunk's drawn plant to
:meth:`ClairvoyantController.bind_plant` and its OU standard normals (N, steps, 3) to
:meth:`~ClairvoyantController.bind_disturbance`; ``sc.disturbance.paths(xi, dt)`` gives every sample the engine will
add after each step (the same coefficients and initial value as the engine's kernel).

**Planning** (in :meth:`~ClairvoyantController.reset`, before the chunk's first step). For each law of
``warm_start`` (``nonlinear``: the shipped conf/controller/nonlinear.yaml law; ``adaptive``: controller=adaptive
(its preset); ``adaptive_tight``: its preset), every run is first rolled out under that causal law on
the engine's own kernel (:class:`fipwc_cli.kernel.Chunk`: the law's reward in a study, bit for bit), then the
whole-episode OCP of :mod:`fipwc_cli.controllers.clairvoyant_ocp` is solved from that trajectory. Each solution's
forces are replayed on the kernel, and per run the candidate with the best REPLAYED reward is kept, the warm
starts' own forces among them (so the bound is never below its warm start). A run none of whose solves succeeded
(IPOPT did not report success, an exception, a non-finite plan) keeps its best warm start's forces and counts one
``solver_failures``.

**Acting.** The kept forces are replayed open loop, one step per call, so the study's reward is the engine's own
replay of the plan (honest by construction; tests/test_clairvoyant.py checks it equals the NLP objective). The
state of every call is checked against the planned one: a run whose state departs from it (its plan was made for
another scenario, e.g. a controller built for ``paper`` run on ``no_zdot``, or a caller adds to its force) is handed
to the nonlinear law for the rest of its run and counted (``plan_departures``).

Per-run counts (:meth:`~ClairvoyantController.run_stats`): ``solver_failures`` (0/1), ``solver_status`` (IPOPT's
return code of the solve whose plan was kept, else of the solve from the first warm start: 0 solved, 1 acceptable,
−1 iteration limit, …, −999 an exception), ``solver_iterations`` and ``solve_time_s`` (all solves of the run;
wall clock, so not reproducible bit for bit, unlike the forces and the reward): these four are results columns.
Also ``nlp_reward`` (the kept solve's NLP objective as a reward; NaN when a warm start was kept), ``warm_reward``
(the best warm start's reward) and ``plan_departures``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.clairvoyant_ocp import NO_CODE, EpisodeOCP
from fipwc_cli.controllers.nonlinear import handover_law
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.model.integrators import per_run
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.validators import choice, integer, number

WARM_LAWS = ("nonlinear", "adaptive", "adaptive_tight")
"""The causal laws a plan may start from (``warm_start``)."""
LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "spral")
"""IPOPT's linear solvers (only mumps ships with CasADi's wheels; the HSL ones need their library)."""
OWN_KEYS = {"max_iter": "ipopt.max_iter", "tol": "ipopt.tol", "linear_solver": "ipopt.linear_solver"}
"""Keys of their own, kept out of ``solver_options`` (one home for each setting)."""
DEPARTURE_TOL = 1e-9
"""Relative (and absolute) tolerance of the check that a state is the planned one [state units]."""


@dataclass
class ClairvoyantConf:
    """The ``controller=clairvoyant`` node's keys, types and defaults (the values of conf/controller/clairvoyant.yaml,
    tested); values are checked by :func:`build_clairvoyant`."""

    name: str = "clairvoyant"
    label: str | None = "Clairvoyant bound (oracle)"  # must contain "oracle"
    warm_start: list[str] = field(default_factory=lambda: ["nonlinear"])  # causal laws to start from: WARM_LAWS
    max_iter: int = 1000  # IPOPT iterations per solve
    tol: float = 1e-8  # IPOPT's convergence tolerance
    linear_solver: str = "mumps"  # IPOPT's linear solver
    jit: bool = True  # compile the per-step derivatives to C (the system C compiler); false: CasADi's interpreter
    solver_options: dict[str, Any] = field(default_factory=lambda: {
        "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive",
        "ipopt.bound_relax_factor": 0.0})  # other CasADi nlpsol / IPOPT options, passed as given


# --------------------------------------------------------------------------- the builder
def _settings(conf: dict[str, Any]) -> dict[str, Any]:
    """The node's keys over the schema's defaults; unknown keys raise."""
    keys = set(asdict(ClairvoyantConf()))
    extra = set(conf) - keys
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller 'clairvoyant'; "
                              f"allowed: {sorted(keys - {'name'})}")
    return {**asdict(ClairvoyantConf()), **conf}


def _label(label) -> str:
    """The label, which must say that this row is an oracle."""
    if "oracle" not in str(label or "").lower():
        raise ControllerError(f"controller=clairvoyant is an oracle (it knows each run's plant and whole disturbance "
                              f"path), so its label must say so, got controller.label={label!r}; e.g. "
                              f"controller.label='Clairvoyant bound (oracle)'")
    return str(label)


def _warm_start(v) -> list[str]:
    """``warm_start``: a non-empty list of distinct names of :data:`WARM_LAWS`."""
    names = [v] if isinstance(v, str) else v
    if not isinstance(names, list | tuple) or not names or len(set(map(str, names))) != len(names) \
            or any(n not in WARM_LAWS for n in names):
        raise ControllerError(f"controller.warm_start must be a non-empty list of distinct laws from "
                              f"{list(WARM_LAWS)}, got {v!r}; e.g. controller.warm_start=[nonlinear,adaptive]")
    return list(names)


def _options(c: dict[str, Any]) -> dict[str, Any]:
    """The nlpsol options: ``solver_options`` with ``max_iter``, ``tol`` and ``linear_solver`` (checked)."""
    so = c["solver_options"]
    if not isinstance(so, dict):
        raise ControllerError(f"controller.solver_options must be a mapping of CasADi/IPOPT options, got {so!r}; "
                              "e.g. controller.solver_options={ipopt.print_level: 0}")
    for key, opt in OWN_KEYS.items():
        if opt in so:
            raise ControllerError(f"controller.solver_options sets {opt!r}: use controller.{key} instead")
    max_iter = integer(c["max_iter"], "max_iter", example=ClairvoyantConf.max_iter, unit="IPOPT iterations")
    tol = number(c["tol"], "tol", example=ClairvoyantConf.tol, positive=True)
    _linear_solver(c["linear_solver"])
    if not isinstance(c["jit"], bool):
        raise ControllerError(f"controller.jit must be true or false, got {c['jit']!r}; e.g. controller.jit=true")
    return {**so, "ipopt.max_iter": max_iter, "ipopt.tol": tol, "ipopt.linear_solver": c["linear_solver"]}


def _linear_solver(name) -> None:
    """``linear_solver``: one of IPOPT's; other than mumps (which ships with CasADi), tried first in a child process,
    since IPOPT crashes the process that destroys a solver whose linear solver failed to load."""
    choice(name, "linear_solver", LINEAR_SOLVERS)
    if name == "mumps":
        return
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.linear_solver": name}
    code = (f"import os, casadi as ca; x = ca.SX.sym('x'); s = ca.nlpsol('s', 'ipopt', {{'x': x, 'f': (x - 1) ** 2}}, "
            f"{opts!r}); s(x0=0); print(s.stats()['return_status'], flush=True); os._exit(0)")
    try:
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        out = r.stdout.strip()
    except (OSError, subprocess.SubprocessError) as e:
        out = str(e)
    if "Solve_Succeeded" not in out:
        raise ControllerError(f"controller.linear_solver={name!r} does not work here (IPOPT: {out or 'crashed'}); "
                              f"e.g. controller.linear_solver=mumps")


def _one_line(e: Exception) -> str:
    lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()]
    hits = [ln for ln in lines if "option" in ln.lower() or "compil" in ln.lower()]
    return (hits or lines or [repr(e)])[-1]


def _problem(sc, options: dict[str, Any], jit: bool) -> EpisodeOCP:
    """The scenario's OCP, tried once at rest (zero path: optimal at once), so options IPOPT rejects fail now."""
    *pc, dt = (float(v) for v in plant_constants(sc.plant, float(sc.sim.dt)))
    try:
        ocp = EpisodeOCP(pc=pc, dt=dt, steps=int(sc.sim.steps), weights=sc.reward.weights,
                         fw=float(sc.reward.force_weight), F_max=sc.sim.F_max, options=options, jit=jit)
    except RuntimeError as e:
        what = "controller.jit=true needs a working C compiler (or set controller.jit=false)" \
            if jit and "compil" in str(e).lower() else "controller.solver_options rejected by ipopt"
        raise ControllerError(f"{what}: {_one_line(e)}") from None
    nominal = np.array([sc.plant.nominal_of(nm) for nm in UNCERTAIN])
    S = ocp.S
    s = ocp.solve(ocp.parameters(np.zeros(6), nominal, np.zeros((S, 3))), np.zeros(7 * S))
    if not s.ok and ("option" in s.status.lower() or s.code == NO_CODE):
        raise ControllerError(f"controller options rejected by ipopt: {s.status}")
    return ocp


def build_clairvoyant(conf: dict[str, Any], sc) -> ClairvoyantController:
    """Build the clairvoyant bound from the plain dict of the ``controller`` node and a scenario.

    Missing keys take :class:`ClairvoyantConf`'s defaults; bad values raise :class:`ControllerError` in one line
    naming the value and the fix. The OCP is built (and its derivatives compiled) once here, for every run.
    """
    c = _settings(conf)
    label = _label(c["label"])
    warm = _warm_start(c["warm_start"])
    options = _options(c)
    ocp = _problem(sc, options, c["jit"])
    return ClairvoyantController(ocp=ocp, sc=sc, warm_start=warm, name=label)


# --------------------------------------------------------------------------- the controller
def warm_law(name: str, sc) -> Controller:
    """A fresh causal law of :data:`WARM_LAWS` for scenario ``sc``."""
    if name in ("adaptive", "adaptive_tight"):
        from fipwc_cli.controllers.adaptive import build_adaptive
        from fipwc_cli.paths import controller_preset

        return build_adaptive(controller_preset(name), sc)  # the preset as Hydra composes it (tested)
    return handover_law(None)


def roll(sc, p, oxi: np.ndarray, law: Controller | None = None, forces: np.ndarray | None = None):
    """Runs on the engine's kernel under a causal ``law`` (reset here) or open loop under ``forces`` (n, S) [N]:
    ``(applied forces (n, S), states after each step (n, S, 6), reward (n,))``, the states as the engine holds
    them (a diverged run frozen)."""
    from fipwc_cli.kernel import Chunk

    ch = Chunk(sc, p, oxi)
    n, S = oxi.shape[0], oxi.shape[1]
    F, X = np.zeros((n, S)), np.zeros((n, S, 6))
    if law is not None:
        law.reset(n)
    for k in range(S):
        u = law(ch.x.copy()) if law is not None else forces[:, k]
        ch.advance(u, k)
        F[:, k] = ch.F
        X[:, k] = ch.x
    return F, X, ch.total.copy()


class ClairvoyantController(Controller):
    """The clairvoyant bound of the module docstring over a chunk of runs (plans made in :meth:`reset`)."""

    def __init__(self, *, ocp: EpisodeOCP, sc, warm_start: list[str], name: str = "clairvoyant") -> None:
        self.name = name
        self.ocp = ocp
        self.sc = sc
        self.steps = int(sc.sim.steps)
        self.warm_start = list(warm_start)
        self.law = handover_law(None)  # after a departure from the plan
        self.p = None
        self.xi: np.ndarray | None = None
        self.force_failure = False  # tests: every solve is treated as failed (the fallback path)
        self._clear(0)

    def _clear(self, n: int) -> None:
        self.n, self.k = n, 0
        self.forces = np.zeros((n, self.steps))
        self.plan_x = np.zeros((n, self.steps + 1, 6))
        self.departed = np.zeros(n, dtype=bool)
        self.stats = {"solver_failures": np.zeros(n, dtype=np.int64), "solver_status": np.zeros(n, dtype=np.int64),
                      "solver_iterations": np.zeros(n, dtype=np.int64), "solve_time_s": np.zeros(n),
                      "nlp_reward": np.full(n, np.nan), "warm_reward": np.full(n, np.nan)}

    # -- the oracle's inputs -------------------------------------------------------------------------------
    def bind_plant(self, p) -> None:
        """The chunk's drawn plant (a PlantParams with (N,) arrays of k1, k2, b1, b2, b3)."""
        self.p = p

    def bind_disturbance(self, xi: np.ndarray) -> None:
        """The chunk's OU standard normals (N, steps, 3): with the scenario, every sample the engine will add."""
        self.xi = np.ascontiguousarray(xi, dtype=np.float64)

    def reset(self, n: int) -> None:
        """Plan every run of the chunk (module docstring); needs :meth:`bind_plant` and :meth:`bind_disturbance`."""
        if self.p is None or self.xi is None or self.xi.shape != (n, self.steps, 3):
            got = None if self.xi is None else self.xi.shape
            raise ControllerError(f"controller=clairvoyant (an oracle) needs the chunk's drawn plant and OU normals "
                                  f"({n}, {self.steps}, 3) before reset({n}), got {got}: call bind_plant(p) and "
                                  f"bind_disturbance(xi) first (the engine does)")
        self._clear(n)
        self._plan()

    def _plan(self) -> None:
        """The kept forces and planned states of every run (module docstring)."""
        n, sc = self.n, self.sc
        y = sc.disturbance.paths(self.xi, float(sc.sim.dt))
        theta = np.stack([per_run(getattr(self.p, nm), n) for nm in UNCERTAIN], -1)
        best = np.full(n, -np.inf)
        solved = np.zeros(n, dtype=bool)
        status = np.full(n, NO_CODE, dtype=np.int64)
        for j, name in enumerate(self.warm_start):
            F, X, r = roll(sc, self.p, self.xi, law=warm_law(name, sc))
            self.stats["warm_reward"] = np.fmax(self.stats["warm_reward"], r)
            take = r > best
            self.forces[take], best[take] = F[take], r[take]
            self.stats["nlp_reward"][take] = np.nan
            sol, nlp, codes, ok = self._solve_all(F, X, theta, y)
            if j == 0:
                status[:] = codes
            solved |= ok
            rs = roll(sc, self.p, self.xi, forces=sol)[2]
            take = ok & (rs > best)
            self.forces[take], best[take] = sol[take], rs[take]
            self.stats["nlp_reward"][take] = nlp[take]
            status[take] = codes[take]
        self.stats["solver_failures"] = (~solved).astype(np.int64)
        self.stats["solver_status"] = status
        self.plan_x[:, 1:] = roll(sc, self.p, self.xi, forces=self.forces)[1]

    def _solve_all(self, F: np.ndarray, X: np.ndarray, theta: np.ndarray, y: np.ndarray):
        """Every run's OCP from the trajectory (F (n, S), X (n, S, 6)): ``(forces (n, S), NLP reward (n,), IPOPT
        codes (n,), success (n,))``; a failed run's forces are the warm start's."""
        ocp, n = self.ocp, self.n
        sol, nlp = F.copy(), np.full(n, np.nan)
        codes, ok = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=bool)
        for i in range(n):
            s = ocp.solve(ocp.parameters(np.zeros(6), theta[i], y[i]), ocp.guess(F[i], X[i]))
            self.stats["solver_iterations"][i] += s.iterations
            self.stats["solve_time_s"][i] += s.seconds
            codes[i], ok[i] = s.code, s.ok and not self.force_failure
            if ok[i]:
                sol[i], nlp[i] = s.forces, s.reward
        return sol, nlp, codes, ok

    def run_stats(self) -> dict[str, np.ndarray]:
        """Per-run counts of the chunk (module docstring)."""
        return {**{k: v.copy() for k, v in self.stats.items()}, "plan_departures": self.departed.astype(np.int64)}

    # -- acting ---------------------------------------------------------------------------------------------
    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n, 6) or self.k >= self.steps:
            raise ValueError(f"clairvoyant controller was planned for {self.n} runs of {self.steps} steps but got "
                             f"states of shape {x.shape} at step {self.k}; call reset(n) first")
        planned = self.plan_x[:, self.k]
        off = ~np.all(np.abs(x - planned) <= DEPARTURE_TOL * (1.0 + np.abs(planned)), axis=1)
        self.departed |= off
        u = self.forces[:, self.k].copy()
        if self.departed.any():
            u[self.departed] = np.asarray(self.law(x[self.departed]), dtype=float)
        self.k += 1
        return u

    def __repr__(self) -> str:
        return f"ClairvoyantController(steps={self.steps}, warm_start={self.warm_start})"
