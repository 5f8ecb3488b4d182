"""controller=mpc and mpc_hybrid (fipwc_cli/controllers/mpc.py, mpc_problem.py, mpc_runtime.py): the MPC equals the
LQR on the linearised plant with no force limit, the force bound holds, studies are reproducible by seed and
independent of the chunk size, a failed or slow solve hands over to the nonlinear law (also mid-run: the stale plan
is dropped) and is counted, the plant inputs (nominal, adaptive, the oracle), the one-source prediction model and its
OU forecast (added after the RK4 step, as the engine adds its sample), the presets equal the schema defaults, and the
config errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
import yaml

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.mpc import MPCConf, MPCHybridConf, build_mpc
from fipwc_cli.controllers.mpc_problem import NO_CODE
from fipwc_cli.controllers.mpc_runtime import SLOW_CODE, MPCController
from fipwc_cli.controllers.nonlinear import NAMES, NonlinearLaw
from fipwc_cli.controllers.nonlinear import shipped_params as shipped_nonlinear_params
from fipwc_cli.controllers.riccati import discrete_model
from fipwc_cli.disturbances import OUDisturbance, Uncertainty, draw_runs
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import m_phi_of, plant_constants
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario, variant
from fipwc_cli.transition import RewardSpec, step_scalar

REPO = Path(__file__).resolve().parents[1]
PLANT = PlantParams()
QW = np.array(RewardSpec().weights)


def preset_yaml(name: str) -> dict:
    """conf/controller/<name>.yaml as written (its own keys, before composition)."""
    return yaml.safe_load((REPO / "conf" / "controller" / f"{name}.yaml").read_text())


def scenario(duration: float = 0.3, name: str = "paper", F_max: float | None = 20.0) -> Scenario:
    sc = Scenario(PLANT, OUDisturbance(), Uncertainty(), SimParams(duration=duration, F_max=F_max), RewardSpec())
    return variant(sc, name)


def conf(name: str = "mpc", **kw) -> dict:
    """A controller node for build_mpc with the settings these tests were written for: SQP's own 25 iterations and
    no drift hand-over (the presets, and so the schema defaults, use max_iter 10 and, for mpc, 0.05 m/s)."""
    return {"name": name, "solver_options": {}, "drift_handover": None, **kw}


def law() -> NonlinearLaw:
    p = shipped_nonlinear_params()
    return NonlinearLaw([p[k] for k in NAMES])


class Recorder(Controller):
    """Wraps a controller and keeps every state it was given and force it requested (the engine saturates
    afterwards)."""

    def __init__(self, ctrl):
        self.ctrl, self.name, self.u, self.x = ctrl, ctrl.name, [], []

    def bind_plant(self, p):
        self.ctrl.bind_plant(p)

    def bind_disturbance(self, xi):
        self.ctrl.bind_disturbance(xi)

    def reset(self, n):
        self.ctrl.reset(n)

    def run_stats(self):
        return self.ctrl.run_stats()

    def __call__(self, x):
        self.x.append(np.array(x))
        u = self.ctrl(x)
        self.u.append(np.array(u))
        return u


# ------------------------------------------------------------ LQR equivalence, force bound, reproducibility, handover
def test_mpc_equals_lqr_on_the_linearised_plant_without_a_limit():
    """Linear model (the RK4 step's Jacobian at 0), no force limit, no disturbance forecast, the Riccati terminal
    cost: the first move is the LQR's −K x for a short horizon, within the solver's tolerance."""
    sc = scenario(F_max=None)
    ctrl = build_mpc(conf(model="linear", terminal="lqr", forecast="none", horizon=8, hold=1, replan=1), sc)
    pc = np.array([PLANT.m_t, PLANT.m_b, PLANT.m_c, PLANT.L, PLANT.g, m_phi_of(PLANT), 0.01])
    A, B = discrete_model(np.array([float(getattr(PLANT, n)) for n in UNCERTAIN]), pc)  # independent: numba + FD
    S = sl.solve_discrete_are(A, B[:, None], np.diag(QW), np.array([[0.1]]))
    K = (B @ S @ A) / (0.1 + B @ S @ B)
    rng = np.random.default_rng(3)
    X = rng.normal(scale=[0.05, 0.05, 0.05, 0.2, 0.05, 0.2], size=(6, 6))
    for x in X:
        ctrl.reset(1)
        u = ctrl(x[None, :])[0]
        assert ctrl.run_stats()["solver_failures"][0] == 0
        np.testing.assert_allclose(u, -K @ x, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("fmax", [20.0, 2.0])
def test_force_bound_holds(fmax):
    sc = scenario(0.3, "paper", F_max=fmax)
    rec = Recorder(build_mpc(conf(horizon=20, replan=5), sc))
    r = rollout(rec, sc, 1000, np.arange(3))
    u = np.array(rec.u)
    assert np.all(np.abs(u) <= fmax * (1 + 1e-6))
    assert np.all(r.max_abs_force <= fmax)
    if fmax == 2.0:
        assert r.max_abs_force.max() > 1.0  # the bound is active, not idle


def test_five_run_study_reproducible_by_seed_and_chunk_size():
    sc = scenario(0.3, "paper")
    node = conf(horizon=20, replan=5, plant="adaptive")
    runs = np.arange(5)
    a = rollout(build_mpc(node, sc), sc, 1000, runs)
    b = rollout(build_mpc(node, sc), sc, 1000, runs)
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(a.max_abs_force, b.max_abs_force)
    c = rollout(build_mpc(node, sc), sc, 1001, runs)
    assert not np.array_equal(a.reward, c.reward)
    ctrl = build_mpc(node, sc)
    parts = [rollout(ctrl, sc, 1000, runs[i:i + 2]) for i in range(0, 5, 2)]
    np.testing.assert_array_equal(np.concatenate([p.reward for p in parts]), a.reward)


def test_forced_solver_failure_hands_over_to_the_law_and_is_counted():
    """Every solve "slow" (max_solve_time 1 ns): every step is the nonlinear law's, bit for bit, and each
    failed solve is counted per run."""
    sc = scenario(0.3, "paper")
    ctrl = build_mpc(conf(horizon=20, replan=5, max_solve_time=1e-9), sc)
    runs = np.arange(3)
    r = rollout(ctrl, sc, 1000, runs)
    ref = rollout(law(), sc, 1000, runs)
    np.testing.assert_array_equal(r.reward, ref.reward)
    st = ctrl.run_stats()
    np.testing.assert_array_equal(st["solver_failures"], [sc.sim.steps // 5] * 3)
    np.testing.assert_array_equal(st["solves"], st["solver_failures"])
    np.testing.assert_array_equal(r.solver_status, SLOW_CODE)  # the engine's column: handed over as too slow
    assert np.all(r.solver_iterations > 0) and np.all(r.solve_time_s > 0)
    # a real solver failure (iteration limit 1) is also handed over and counted, and the study goes on
    ctrl = build_mpc(conf(horizon=20, replan=5, solver_options={"max_iter": 1}), sc)
    r = rollout(ctrl, sc, 1000, runs)
    assert ctrl.run_stats()["solver_failures"].sum() > 0 and np.all(np.isfinite(r.reward))
    np.testing.assert_array_equal(r.solver_status, -1)  # IPOPT's Maximum_Iterations_Exceeded
    st = ctrl.run_stats()
    assert np.all((r.solver_iterations > 0) & (r.solver_iterations <= st["solves"]))  # ≤ 1 iteration per solve


@pytest.mark.parametrize("name", ["mpc", "mpc_hybrid"])
def test_a_solve_failing_mid_run_hands_over_instead_of_keeping_the_stale_plan(name):
    """Solves succeed until step FAIL and then fail (the solver raising, as CasADi does): from the failed solve's
    step on, every applied force is the hand-over law's on the measured state, bit for bit (plain: law(x); hybrid:
    law(x) with no correction), never the last good plan's, and each failed solve is counted."""
    FAIL, replan = 10, 5
    sc = scenario(0.3, "paper")
    ctrl = build_mpc(conf(name, horizon=20, replan=replan), sc)
    solve = ctrl.problem.solve

    def solve_then_fail(*args):
        return solve(*args) if ctrl.k < FAIL else (False, None, None, None, "failed (test)", 0.0, 0)

    ctrl.problem.solve = solve_then_fail
    rec = Recorder(ctrl)
    rollout(rec, sc, 1000, np.arange(1))
    x, u = np.concatenate(rec.x), np.concatenate(rec.u)
    handover = law()(x)
    assert not np.allclose(u[replan:FAIL], handover[replan:FAIL])  # a plan was in force before the failure
    np.testing.assert_array_equal(u[FAIL:], handover[FAIL:])
    st = ctrl.run_stats()
    n_solves = sc.sim.steps // replan
    np.testing.assert_array_equal(st["solves"], [n_solves])
    np.testing.assert_array_equal(st["solver_failures"], [n_solves - FAIL // replan])
    np.testing.assert_array_equal(st["solver_status"], [NO_CODE])  # a status IPOPT has no code for


def test_drift_handover_latches_to_the_law_and_stops_solving():
    sc = scenario(0.3, "paper")
    rec = Recorder(build_mpc(conf(horizon=20, replan=5, drift_handover=1e-6), sc))
    rollout(rec, sc, 1000, np.arange(2))
    st = rec.ctrl.run_stats()
    assert st["drift_handover"].all()
    np.testing.assert_array_equal(st["solves"], [1, 1])  # the solve at step 0, before any drift was inferred
    assert len(rec.u) == sc.sim.steps


# ------------------------------------------------------------------ the model and the plant inputs
def test_prediction_model_is_the_projects_rk4_step():
    import casadi as ca

    ctrl = build_mpc(conf(horizon=10), scenario())
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 6))
    F = rng.normal(size=4) * 5
    th = np.array([float(getattr(PLANT, n)) for n in UNCERTAIN])
    ours = np.stack([np.asarray(ctrl.problem.step(x[i], F[i], ca.DM(th))).ravel() for i in range(4)])
    np.testing.assert_allclose(ours, rk4_step(x, F, PLANT, 0.01), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["mpc", "mpc_hybrid"])
def test_prediction_adds_the_ou_forecast_after_the_rk4_step_as_the_engine_does(name):
    """The NLP's predicted trajectory (MPCProblem.prediction: the transcription's own steps) for a force sequence
    and the OU forecast from a last sample equals the engine's step rule (transition.step_scalar: the RK4 step, then
    the sample added to ż, φ̇, θ̇) fed with that forecast, to 1e-12; and the NLP's shooting gaps vanish on the
    engine's trajectory, so the solver sees the same model."""
    sc = scenario(F_max=None)
    pr = build_mpc(conf(name, horizon=10, hold=5, forecast="mean"), sc).problem
    a, c, _, on = sc.disturbance.coefficients(sc.sim.dt)
    assert np.all(on == 1) and np.all(a > 0)  # the forecast is not zero: where it is added matters
    rng = np.random.default_rng(7)
    x0 = rng.normal(scale=[0.05, 0.05, 0.05, 0.2, 0.05, 0.2])
    th = np.array([float(getattr(PLANT, n)) for n in UNCERTAIN])
    y = rng.normal(scale=0.05, size=3)
    U = rng.normal(scale=3.0, size=pr.nc)
    p = np.r_[x0, th, y, 0.0]
    ours = np.asarray(pr.prediction()(p, U))
    pc, spec, base = plant_constants(PLANT, sc.sim.dt), sc.reward, law()
    x, yk, ref = x0, y, []
    for j in range(pr.horizon):
        yk = on * (a * yk + c)
        F = U[j // pr.hold] + (base(x[None, :])[0] if pr.hybrid else 0.0)
        *x, _, bad = step_scalar(*x, F, *th, *pc, *yk, np.array(spec.weights), spec.force_weight, spec.bound,
                                 spec.diverged_reward)
        x = np.array(x)
        assert not bad
        ref.append(x)
    ref = np.array(ref)
    np.testing.assert_allclose(ours, ref.T, rtol=1e-12, atol=1e-12)
    ends = ref[pr.hold - 1::pr.hold]  # the state at the end of each interval: the shooting variables X
    _, gaps = pr.solver.oracle()(np.r_[U, ends.ravel()], p)
    assert pr.ng == pr.nc * 6  # no force rows (no force limit): g is the shooting gaps
    np.testing.assert_allclose(np.asarray(gaps).ravel(), 0.0, atol=1e-12)


def test_oracle_infers_the_ou_sample_exactly_and_needs_the_drawn_plant():
    sc = scenario(0.1, "paper")
    runs = np.arange(2)
    pxi, _ = draw_runs(1000, runs, 1)
    p = sc.uncertainty.apply(sc.plant, pxi)
    node = conf(plant="true", label="MPC (true plant, oracle)", horizon=10, replan=5)
    ctrl = build_mpc(node, sc)
    ctrl.bind_plant(p)
    r = rollout(ctrl, sc, 1000, runs, record=True)
    np.testing.assert_allclose(ctrl.yhat, r.trajectory["disturbance"][:, -2], atol=1e-12)
    # the engine binds the chunk's drawn plants itself (batch.rollout): fipwc mc controller=mpc_oracle works
    again = build_mpc(node, sc)
    r2 = rollout(again, sc, 1000, runs, record=True)
    np.testing.assert_array_equal(r2.reward, r.reward)
    np.testing.assert_array_equal(again.yhat, ctrl.yhat)


def test_adaptive_input_reuses_the_filter_with_the_applied_force():
    sc = scenario(0.3, "no_zdot")
    ctrl = build_mpc(conf(plant="adaptive", horizon=20), sc)
    rollout(ctrl, sc, 1000, np.arange(2))
    np.testing.assert_array_equal(ctrl.adaptive.Fprev, ctrl.Fprev)
    assert np.all(ctrl.adaptive.estimates()["k1"][1] < 0.5 * ctrl.adaptive.sd[0])  # it learnt something


def test_hybrid_no_worse_than_its_law_on_the_horizon_and_bound():
    sc = scenario(0.3, "no_zdot")
    ctrl = build_mpc(conf("mpc_hybrid", horizon=20, delta_max=3.0), sc)
    assert ctrl.problem.hybrid
    r = rollout(ctrl, sc, 1000, np.arange(2))
    assert np.all(np.isfinite(r.reward)) and ctrl.run_stats()["solver_failures"].sum() == 0
    ctrl.reset(1)
    x = np.array([[0.0, 0.0, 0.05, 0.0, 0.02, 0.0]])
    u = ctrl(x)[0]
    assert abs(u - law()(x)[0]) <= 3.0 + 1e-6


# ------------------------------------------------------------------ config
def test_presets_give_every_key_and_build():
    for name, schema in (("mpc", MPCConf), ("mpc_hybrid", MPCHybridConf)):
        preset = preset_yaml(name)
        preset.pop("defaults")
        assert set(preset) == {f.name for f in dataclasses.fields(schema)}
    assert set(preset_yaml("mpc_oracle")) == {"defaults", "label", "plant"}  # the rest is mpc.yaml's
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.config import register_configs
    from fipwc_cli.validate import compose

    register_configs()
    for name, label in (("mpc", "mpc"), ("mpc_hybrid", "mpc_hybrid"), ("mpc_oracle", "MPC (true plant, oracle)")):
        cfg = compose([f"controller={name}", "sim.duration=0.1"])
        ctrl = controller_from_cfg(cfg, scenario_from_cfg(cfg))
        assert isinstance(ctrl, MPCController) and ctrl.name == label
    assert "oracle" in ctrl.name.lower() and ctrl.plant == "true"


@pytest.mark.parametrize(("name", "schema"), [("mpc", MPCConf), ("mpc_hybrid", MPCHybridConf)])
def test_preset_values_are_the_schema_defaults(name, schema):
    """Defaults live once: every key of conf/controller/<name>.yaml (but name, label and defaults) equals its schema's
    default, so a plain dict given to build_mpc and a composed config mean the same controller."""
    preset = preset_yaml(name)
    keys = sorted(set(preset) - {"name", "label", "defaults"})
    default = dataclasses.asdict(schema())
    assert {k: preset[k] for k in keys} == {k: default[k] for k in keys}


@pytest.mark.parametrize(("change", "match"), [
    ({"horizon": 0}, r"horizon must be an integer ≥ 1.*got 0"),
    ({"replan": 60, "horizon": 50}, r"replan \(60 steps\) must not exceed controller.horizon \(50 steps\)"),
    ({"horizon": 12, "hold": 5}, r"multiple of controller.hold"),
    ({"plant": "estimated"}, r"controller.plant must be one of \['nominal', 'adaptive', 'true'\], got 'estimated'"),
    ({"plant": "true"}, r"oracle.*label must say so"),
    ({"solver_options": {"no_such_option": 1}}, r"solver_options rejected by sqpmethod: .*no_such_option"),
    ({"solver": "ipopt", "solver_options": {"ipopt.no_such_option": 1}}, r"rejected by ipopt"),
    ({"solver": "nosuchsolver"}, r"controller.solver must be a CasADi NLP solver"),
    ({"forecast": "perfect"}, r"forecast must be one of"),
    ({"delta_max": 2.0}, r"delta_max .* needs controller.base=nonlinear"),
    ({"adaptive": {"iterations": 2}}, r"only with controller.plant=adaptive"),
    ({"plant": "adaptive", "adaptive": {"iterations": 0}}, r"controller.adaptive: .*iterations"),
    ({"gain": 3}, r"unknown key\(s\) \['gain'\]"),
    ({"max_solve_time": 0}, r"max_solve_time must be positive, got 0; e.g. controller.max_solve_time="),
    ({"drift_handover": -0.1}, r"drift_handover must be positive, got -0.1; e.g. "),
])
def test_bad_config_raises_one_line_naming_the_value(change, match):
    with pytest.raises(ControllerError, match=match) as e:
        build_mpc({"name": "mpc", "horizon": 10, **change}, scenario())
    assert "\n" not in str(e.value)


def test_bad_input_on_the_cli_exits_2_and_writes_nothing(in_process, tmp_path):
    # in-process (tests/conftest.in_process): a config check, not the CLI's own parsing
    code, out, err = in_process("mc", "--runs", "2", "--no-progress", "controller=mpc", "controller.horizon=0",
                                "sim.duration=0.1")
    assert code == 2, err
    assert "controller.horizon must be an integer" in err + out
    assert "Traceback" not in err
    assert not any(p.suffix == ".parquet" for p in Path(tmp_path).rglob("*"))


def test_a_study_records_solver_failures_per_run_and_the_oracle_runs_from_the_cli(tmp_path, in_process):
    """The results gain a solver_failures column (0 for every other controller); controller=mpc_oracle runs as
    a plain `fipwc mc` (the engine gives it the drawn plants). In-process (tests/conftest.in_process)."""
    import pandas as pd

    for preset in ("mpc_oracle", "pd"):
        code, _, err = in_process("mc", "-c", preset, "--runs", "3", "--no-progress", "sim.duration=0.1",
                                  "mc.bootstrap=5", "threads=1")
        assert code == 0, err
    dfs = {str(df["controller"].iloc[0]): df for df in (pd.read_parquet(d / "results.parquet")
                                                        for d in (tmp_path / "outputs" / "studies").iterdir())}
    for col in ("solver_failures", "solver_status", "solver_iterations", "solve_time_s"):
        assert dfs["pd"][col].eq(0).all(), col  # a controller that solves nothing
    oracle = dfs["MPC (true plant, oracle)"]
    assert oracle["solver_failures"].dtype == np.int64 and len(oracle) == 3
    assert oracle["solver_status"].eq(0).all() and oracle["solver_iterations"].gt(0).all()
    assert oracle["solve_time_s"].gt(0).all() and oracle["solve_time_s"].dtype == np.float64
