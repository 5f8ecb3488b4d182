r"""Nonlinear model-predictive control on CasADi (``controller=mpc``, and ``controller=mpc_hybrid``): the config
schemas and the builder.

The controller is three modules: :mod:`fipwc_cli.controllers.mpc_problem` (the prediction model, the project's RK4
step on CasADi symbols with the OU forecast added after each step as the engine adds it, and the optimal control
problem with its equations), :mod:`fipwc_cli.controllers.mpc_runtime` (:class:`MPCController`: re-planning, plant
and disturbance inputs, the hand-over to the nonlinear law) and this one (:class:`MPCConf`, :class:`MPCHybridConf`,
:data:`SOLVER_DEFAULTS` and :func:`build_mpc`, which checks the ``controller`` node and builds both).

Units are SI throughout (m, rad, s, N). The presets ``conf/controller/mpc.yaml`` and ``mpc_hybrid.yaml`` give every
key; a plain dict given to :func:`build_mpc` takes the schema's defaults for the keys it lacks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from fipwc_cli.controllers.mpc_problem import NX, NY, MPCProblem, casadi, dare_nominal, step_function
from fipwc_cli.controllers.mpc_runtime import MPCController
from fipwc_cli.controllers.nonlinear import handover_law
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.validators import choice, flag, integer, number, plant_input

PLANTS = ("nominal", "adaptive", "true")
MODELS = ("nonlinear", "linear")
FORECASTS = ("mean", "hold", "none")
TERMINALS = ("none", "lqr", "rest")
BASES = ("none", "nonlinear")

SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "sqpmethod": {"qpsol": "qrqp", "max_iter": 25, "print_time": False, "print_header": False,
                  "show_eval_warnings": False,
                  "print_iteration": False, "print_status": False,
                  "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                    "error_on_fail": False}},
    "ipopt": {"print_time": False, "show_eval_warnings": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
              "ipopt.max_iter": 100, "ipopt.tol": 1e-6, "ipopt.warm_start_init_point": "yes"},
    "fatrop": {"print_time": False, "show_eval_warnings": False, "fatrop": {"print_level": 0, "max_iter": 100}},
}
"""Solver options merged under ``solver_options`` (one level deep for dict values such as ``qpsol_options``)."""


@dataclass
class MPCConf:
    """The ``controller=mpc`` node's keys, types and defaults (values checked by :func:`build_mpc`). The defaults
    equal ``conf/controller/mpc.yaml``'s values (tests/test_mpc.py checks it)."""

    name: str = "mpc"
    label: str | None = None
    plant: str = "nominal"  # nominal | adaptive | true (an oracle)
    model: str = "nonlinear"  # nonlinear (the RK4 step) | linear (its Jacobian at 0)
    horizon: int = 30  # steps of dt
    hold: int = 5  # steps each planned force is held (divides horizon)
    replan: int = 5  # steps between solves (≤ horizon)
    forecast: str = "mean"  # OU samples ahead: mean | hold | none
    terminal: str = "none"  # none | lqr | rest
    angle_limit: float | None = None  # rad; soft limit on |φ|, |θ| in the prediction
    angle_weight: float = 100.0  # weight of that penalty
    base: str = "none"  # none | nonlinear (plan a correction on top of the nonlinear law)
    delta_max: float | None = None  # N; bound on that correction (base: nonlinear); null: none
    warm_start: bool = True
    solver: str = "sqpmethod"  # sqpmethod | ipopt | fatrop (its stage order) | any CasADi nlpsol plugin
    solver_options: dict[str, Any] = field(default_factory=lambda: {"max_iter": 10})  # over SOLVER_DEFAULTS
    jit: bool = False  # compile the NLP's functions to C (cached; the same bits, faster solves; mpc_jit.py)
    max_solve_time: float | None = None  # s; slower solves are handed over (null: no limit)
    drift_handover: float | None = 0.05  # m/s; once the inferred |y_ż| exceeds it, the law for the rest of the run
    handover_params: dict[str, float] | None = None  # null: conf/controller/nonlinear.yaml
    adaptive: dict[str, Any] = field(default_factory=dict)  # options of the adaptive filter (plant: adaptive)


@dataclass
class MPCHybridConf(MPCConf):
    """``controller=mpc_hybrid``: the same keys, with ``base: nonlinear``, ``delta_max: 5`` and no drift hand-over
    by default (``conf/controller/mpc_hybrid.yaml``'s values)."""

    name: str = "mpc_hybrid"
    base: str = "nonlinear"
    delta_max: float | None = 5.0
    drift_handover: float | None = None


SCHEMAS = {"mpc": MPCConf, "mpc_hybrid": MPCHybridConf}
KEYS = frozenset(f.name for f in fields(MPCConf))

_EXAMPLES = {"angle_limit": 3.0, "max_solve_time": 0.05}
"""Examples for the error messages of the keys that are null by default in both schemas."""


def _example(key: str):
    """A good value of scalar ``key`` for an error message: its schema default (mpc's, else mpc_hybrid's), or for
    a key that is null in both, :data:`_EXAMPLES`'."""
    for schema in (MPCConf, MPCHybridConf):
        if getattr(schema, key) is not None:
            return getattr(schema, key)
    return _EXAMPLES[key]


# --------------------------------------------------------------------------- the builder
def _settings(conf: dict[str, Any]) -> dict[str, Any]:
    """The node's keys over its schema's defaults (:class:`MPCConf`, :class:`MPCHybridConf`); unknown names and keys
    raise."""
    conf = dict(conf)
    kind = conf.get("name", "mpc")
    if kind not in SCHEMAS:
        raise ControllerError(f"build_mpc needs controller.name 'mpc' or 'mpc_hybrid', got {kind!r}")
    extra = set(conf) - KEYS
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller {kind!r}; "
                              f"allowed: {sorted(KEYS - {'name'})}")
    return {**asdict(SCHEMAS[kind]()), **conf}


def _steps(c: dict[str, Any]) -> tuple[int, int, int]:
    """``(horizon, hold, replan)`` [steps of dt], checked: hold divides horizon, replan ≤ horizon."""
    horizon, hold, replan = (integer(c[k], k, example=_example(k), unit="steps of dt")
                             for k in ("horizon", "hold", "replan"))
    if horizon % hold:
        raise ControllerError(f"controller.horizon ({horizon} steps) must be a multiple of controller.hold "
                              f"({hold} steps); e.g. controller.horizon={max(hold, horizon // hold * hold)}")
    if replan > horizon:
        raise ControllerError(f"controller.replan ({replan} steps) must not exceed controller.horizon "
                              f"({horizon} steps): the plan would run out; lower replan or raise horizon")
    return horizon, hold, replan


def _numbers(c: dict[str, Any], base: str) -> dict[str, float | None]:
    """The numeric keys, checked (null where allowed): angle_limit, angle_weight, drift_handover, delta_max,
    max_solve_time."""
    out = {k: number(c[k], k, example=_example(k), positive=True, allow_none=True)
           for k in ("angle_limit", "drift_handover", "delta_max", "max_solve_time")}
    out["angle_weight"] = number(c["angle_weight"], "angle_weight", example=_example("angle_weight"), nonneg=True)
    if out["delta_max"] is not None and base != "nonlinear":
        raise ControllerError("controller.delta_max bounds the correction on top of the nonlinear law: it needs "
                              "controller.base=nonlinear (controller=mpc_hybrid)")
    return out


def _solver(c: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """``(solver, options)``: a CasADi nlpsol plugin and :data:`SOLVER_DEFAULTS` merged under ``solver_options``."""
    solver, so = c["solver"], c["solver_options"]
    if not isinstance(solver, str) or not casadi().has_nlpsol(solver):
        raise ControllerError(f"controller.solver must be a CasADi NLP solver such as 'sqpmethod' or 'ipopt', "
                              f"got {solver!r}; e.g. controller.solver={_example('solver')}")
    if not isinstance(so, dict):
        raise ControllerError(f"controller.solver_options must be a mapping of solver options, got {so!r}; "
                              "e.g. controller.solver_options={max_iter: 10}")
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SOLVER_DEFAULTS.get(solver, {}).items()}
    for k, v in so.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return solver, out


def _adaptive_filter(c: dict[str, Any], plant: str, sc):
    """The adaptive controller whose filter gives ``plant: adaptive`` its estimates (None for any other plant)."""
    ad = c["adaptive"] or {}
    if not isinstance(ad, dict):
        raise ControllerError(f"controller.adaptive must be a mapping of controller=adaptive options, got {ad!r}; "
                              "e.g. controller.adaptive={iterations: 2}")
    if plant != "adaptive":
        if ad:
            raise ControllerError(f"controller.adaptive options are used only with controller.plant=adaptive, got "
                                  f"{sorted(ad)} with plant={plant!r}")
        return None
    from fipwc_cli.controllers.adaptive import build_adaptive

    try:
        return build_adaptive({"name": "adaptive", **ad}, sc)
    except ControllerError as e:
        raise ControllerError(f"controller.adaptive: {e}") from None


def _one_line(e: Exception) -> str:
    lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()]
    for ln in lines:
        if "option" in ln.lower():
            return ln
    return lines[-1] if lines else repr(e)


def _problem(sc, solver: str, options: dict[str, Any], nominal: np.ndarray, **kw) -> MPCProblem:
    """The NLP for scenario ``sc``, tried once at x = 0, so options the library rejects fail now, in one line."""
    *pc, dt = (float(v) for v in plant_constants(sc.plant, float(sc.sim.dt)))
    weights, fw = np.asarray(sc.reward.weights, dtype=float), float(sc.reward.force_weight)
    a, cc, _, on = sc.disturbance.coefficients(sc.sim.dt)
    S = None
    if kw["terminal"] == "lqr":
        S = dare_nominal(step_function(casadi(), pc, dt, "nonlinear"), nominal, weights, fw)[0]
    try:
        problem = MPCProblem(pc=pc, dt=dt, weights=weights, fw=fw, ou=(a, cc, on), F_max=sc.sim.F_max,
                             S=S, solver=solver, options=options, **kw)
        p0 = np.r_[np.zeros(NX), nominal, np.zeros(NY), 0.0]
        ok, _, _, _, status, _, _ = problem.solve(p0, np.asarray(problem.guess(p0)).ravel(), None, None)
    except RuntimeError as e:
        raise ControllerError(f"controller.solver_options rejected by {solver}: {_one_line(e)}") from None
    if not ok and "option" in status.lower():
        raise ControllerError(f"controller.solver_options rejected by {solver}: {status}")
    return problem


def build_mpc(conf: dict[str, Any], sc) -> MPCController:
    """Build the MPC from the plain dict of the ``controller`` node and a :class:`~fipwc_cli.sim.scenario.Scenario`.

    Missing keys take the schema's defaults (:class:`MPCConf`, or :class:`MPCHybridConf` for ``name: mpc_hybrid``,
    which are the presets' values); bad values
    raise :class:`ControllerError` with a one-line message naming the value and the fix. The solver is built and
    tried once at x = 0 here, so options the library rejects fail now, with its message.
    """
    c = _settings(conf)
    horizon, hold, replan = _steps(c)
    plant = plant_input(c["plant"], c["label"], PLANTS, oracle_label="MPC (true plant, oracle)")
    model, forecast, terminal, base = (choice(c[k], k, ch) for k, ch in (
        ("model", MODELS), ("forecast", FORECASTS), ("terminal", TERMINALS), ("base", BASES)))
    for key in ("warm_start", "jit"):
        flag(c[key], key, example=str(_example(key)).lower())
    v = _numbers(c, base)
    solver, options = _solver(c)
    law = handover_law(c["handover_params"])
    adaptive = _adaptive_filter(c, plant, sc)
    nominal = np.array([sc.plant.nominal_of(nm) for nm in UNCERTAIN])
    problem = _problem(sc, solver, options, nominal, horizon=horizon, hold=hold, forecast=forecast, model=model,
                       terminal=terminal, angle_limit=v["angle_limit"], angle_weight=v["angle_weight"],
                       base_law=law if base == "nonlinear" else None, guess_law=law, delta_max=v["delta_max"],
                       jit=c["jit"])
    return MPCController(problem=problem, plant=plant, nominal=nominal, sc=sc, law=law, replan=replan,
                         warm_start=c["warm_start"], max_solve_time=v["max_solve_time"], adaptive=adaptive,
                         drift=v["drift_handover"], name=str(c["label"] or c["name"]))
