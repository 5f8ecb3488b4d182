"""controller=clairvoyant (fipwc_cli/controllers/clairvoyant.py, clairvoyant_ocp.py), on short episodes: the engine's
reward of every run is the NLP objective (the plan is the engine's own step, OU sample after RK4, the paper's reward
with its force term), the bound is never below its warm start and beats it, the hand-assembled Jacobian and Hessian
equal CasADi's automatic ones, studies are reproducible bit for bit, a failed solve keeps the law's forces and is
counted, a plan made for another scenario is detected, the preset equals the schema, and the config errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers.clairvoyant import ClairvoyantConf, build_clairvoyant
from fipwc_cli.controllers.clairvoyant_ocp import EpisodeOCP, casadi
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import plant_constants
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose

REPO = Path(__file__).resolve().parents[1]
SHORT = ["sim.duration=0.5"]  # 50 steps: a solve takes milliseconds
RUNS = np.arange(3)


def _study(ovs: list[str], seed: int = 0, runs=RUNS, sc=None):
    """``(result, run_stats, controller)`` of a short clairvoyant study with overrides ``ovs``."""
    cfg = compose(["controller=clairvoyant", *SHORT, *ovs])
    sc = scenario_from_cfg(cfg) if sc is None else sc
    ctrl = controller_from_cfg(cfg, sc)
    res = rollout(ctrl, sc, seed, runs)
    return res, ctrl.run_stats(), ctrl


def _law(name: str, ovs: list[str], seed: int = 0, runs=RUNS) -> np.ndarray:
    cfg = compose([f"controller={name}", *SHORT, *ovs])
    return rollout(controller_from_cfg(cfg, scenario_from_cfg(cfg)), scenario_from_cfg(cfg), seed, runs).reward


@pytest.fixture(scope="module")
def paper():
    """The preset as shipped (compiled derivatives) on the paper scenario."""
    return _study([])


@pytest.mark.parametrize("ovs", [[], ["disturbance=no_zdot"], ["sim=unbounded"]], ids=["paper", "no_zdot", "unbounded"])
def test_the_engines_reward_is_the_nlp_objective_and_beats_the_law(paper, ovs):
    """The study's reward is the engine's replay of the plan; it equals IPOPT's objective (so the NLP is the
    engine's own step and reward) and is above the nonlinear law's on every run (common random numbers)."""
    res, st, _ = paper if not ovs else _study(["controller.jit=false", *ovs])
    law = _law("nonlinear", ovs)
    assert np.all(st["solver_failures"] == 0) and np.all(st["solver_status"] == 0)
    np.testing.assert_allclose(res.reward, st["nlp_reward"], rtol=1e-8, atol=0)
    np.testing.assert_array_equal(st["warm_reward"], law)  # the warm start is the law's own run, bit for bit
    assert np.all(res.reward > law + 1e-3 * np.abs(law)), (res.reward, law)
    assert np.all(st["solver_iterations"] > 0) and np.all(st["solve_time_s"] > 0)
    for col in ("solver_failures", "solver_status", "solver_iterations", "solve_time_s"):  # the results columns
        np.testing.assert_array_equal(getattr(res, col), st[col])
    assert np.all(st["plan_departures"] == 0) and not res.diverged.any()


def test_the_compiled_and_the_interpreted_derivatives_give_the_same_plans(paper):
    res = _study(["controller.jit=false"])[0]
    np.testing.assert_allclose(res.reward, paper[0].reward, rtol=1e-9)


def test_the_force_bound_holds_and_is_used():
    """With sim.F_max = 2 N the optimal forces reach the limit and never pass it (so the engine's saturation
    leaves the plan as it is)."""
    res, st, ctrl = _study(["controller.jit=false", "sim.F_max=2.0"])
    assert np.all(np.abs(ctrl.forces) <= 2.0) and np.abs(ctrl.forces).max() > 2.0 - 1e-6
    assert res.saturated_frac.max() < 1  # the replay applies the planned forces (none beyond the limit)
    np.testing.assert_allclose(res.reward, st["nlp_reward"], rtol=1e-8)


def test_two_warm_starts_keep_the_best_replay_per_run():
    res, st, _ = _study(["controller.jit=false", "controller.warm_start=[nonlinear,adaptive]"])
    laws = np.maximum(_law("nonlinear", []), _law("adaptive", []))
    np.testing.assert_array_equal(st["warm_reward"], laws)
    assert np.all(res.reward >= laws)
    np.testing.assert_allclose(res.reward, st["nlp_reward"], rtol=1e-8)


def test_same_seed_same_bits_and_run_i_is_independent_of_its_chunk():
    a, sa, ca_ = _study(["controller.jit=false"], seed=3)
    b, sb, cb = _study(["controller.jit=false"], seed=3)
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(ca_.forces, cb.forces)
    np.testing.assert_array_equal(sa["solver_iterations"], sb["solver_iterations"])
    one, _, _ = _study(["controller.jit=false"], seed=3, runs=np.array([2]))
    assert one.reward[0] == a.reward[2]


@pytest.mark.parametrize("how", ["iteration_limit", "forced"])
def test_a_failed_solve_keeps_the_laws_forces_and_is_counted(how):
    """IPOPT stopped by its iteration limit (a real failure) or every solve treated as failed: the study does not
    stop, the run is the nonlinear law's bit for bit, and counted."""
    if how == "iteration_limit":
        res, st, _ = _study(["controller.jit=false", "controller.max_iter=1"])
        assert np.all(st["solver_status"] == -1)  # Maximum_Iterations_Exceeded
        np.testing.assert_array_equal(res.solver_status, -1)  # and so is the engine's column
    else:
        cfg = compose(["controller=clairvoyant", *SHORT, "controller.jit=false"])
        sc = scenario_from_cfg(cfg)
        ctrl = controller_from_cfg(cfg, sc)
        ctrl.force_failure = True
        res, st = rollout(ctrl, sc, 0, RUNS), ctrl.run_stats()
    np.testing.assert_array_equal(res.reward, _law("nonlinear", []))
    np.testing.assert_array_equal(res.solver_failures, 1)  # the engine's column
    assert np.all(st["solver_failures"] == 1) and np.all(np.isnan(st["nlp_reward"]))


def test_a_solve_whose_replay_is_worse_than_its_warm_start_is_not_kept(monkeypatch):
    """A solve IPOPT calls successful is kept only if its replay beats the warm start: here every 'solution' is
    zero force (and claims a perfect objective); the study keeps the law's forces, and it is no solver failure."""
    from fipwc_cli.controllers.clairvoyant_ocp import Solve

    cfg = compose(["controller=clairvoyant", *SHORT, "controller.jit=false"])
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    monkeypatch.setattr(ctrl.ocp, "solve", lambda p, w0: Solve(True, np.zeros(ctrl.steps), 0.0, "Solve_Succeeded",
                                                                  0, 3, 0.01))
    res, st = rollout(ctrl, sc, 0, RUNS), ctrl.run_stats()
    np.testing.assert_array_equal(res.reward, _law("nonlinear", []))
    assert np.all(st["solver_failures"] == 0) and np.all(np.isnan(st["nlp_reward"]))


def test_a_plan_for_another_scenario_is_detected_and_handed_to_the_law():
    """Built for the paper scenario (its ż gusts in the plan) but run on no_zdot: the states depart from the plan at
    the first step, and the nonlinear law takes over (counted), instead of a stale open-loop plan."""
    cfg = compose(["controller=clairvoyant", *SHORT, "controller.jit=false"])
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    res = rollout(ctrl, variant(sc, "no_zdot"), 0, RUNS)
    assert np.all(ctrl.run_stats()["plan_departures"] == 1) and np.all(np.isfinite(res.reward))


def test_reset_without_the_oracles_inputs_is_refused():
    cfg = compose(["controller=clairvoyant", *SHORT, "controller.jit=false"])
    ctrl = controller_from_cfg(cfg, scenario_from_cfg(cfg))
    with pytest.raises(ControllerError, match=r"needs the chunk's drawn plant and OU normals \(2, 50, 3\)"):
        ctrl.reset(2)


def test_the_assembled_jacobian_and_hessian_equal_casadis_automatic_ones():
    """The per-step blocks gathered into the NLP's Jacobian and upper-triangular Hessian of the Lagrangian
    (clairvoyant_ocp.jacobian_pattern, hessian_pattern) against CasADi's AD of the same f and g, at a random point."""
    ca = casadi()
    sc = scenario_from_cfg(compose([]))
    *pc, dt = (float(v) for v in plant_constants(sc.plant, 0.01))
    S = 4
    ocp = EpisodeOCP(pc=pc, dt=dt, steps=S, weights=sc.reward.weights, fw=0.1, F_max=20.0,
                     options={"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}, jit=False)
    w, p, f, g = (ocp.nlp[k] for k in ("x", "p", "f", "g"))
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    ref_j = ca.Function("rj", [w, p], [ca.jacobian(g, w)])
    ref_h = ca.Function("rh", [w, p, lf, lg], [ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    ref_g = ca.Function("rg", [w, p], [ca.gradient(f, w)])
    rng = np.random.default_rng(1)
    wv, pv = rng.normal(size=w.numel()), np.r_[rng.normal(size=6) * 0.3, 1 + rng.random(5), rng.normal(size=3 * S)]
    lfv, lgv = 0.7, rng.normal(size=g.numel())
    np.testing.assert_allclose(ca.densify(ocp.derivatives["jac_g"](wv, pv)[1]).full(), ref_j(wv, pv).full(),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ca.densify(ocp.derivatives["hess_lag"](wv, pv, lfv, lgv)).full(),
                               ca.densify(ref_h(wv, pv, lfv, lgv)).full(), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(ocp.derivatives["grad_f"](wv, pv)[1].full(), ref_g(wv, pv).full(), rtol=1e-12)


def test_preset_values_are_the_schema_defaults():
    preset = yaml.safe_load((REPO / "conf" / "controller" / "clairvoyant.yaml").read_text())
    preset.pop("defaults")
    assert preset == dataclasses.asdict(ClairvoyantConf())
    assert "oracle" in preset["label"].lower()
    from fipwc_cli.controllers.registry import CONTROLLERS

    kind = CONTROLLERS["clairvoyant"]
    assert kind.memory and not kind.learned and kind.schema is ClairvoyantConf


@pytest.mark.parametrize(("change", "match"), [
    ({"label": "best"}, r"is an oracle .* its label must say so, got controller.label='best'; e.g. controller.label="),
    ({"label": None}, r"its label must say so, got controller.label=None"),
    ({"warm_start": ["nonlinear", "lqr"]}, r"warm_start must be a non-empty list of distinct laws from \['nonlinear', "
                                           r"'adaptive', 'adaptive_tight'\], got \['nonlinear', 'lqr'\]"),
    ({"warm_start": []}, r"warm_start must be a non-empty list"),
    ({"warm_start": ["nonlinear", "nonlinear"]}, r"warm_start must be a non-empty list of distinct"),
    ({"max_iter": 0}, r"controller.max_iter must be an integer ≥ 1 \(IPOPT iterations\), got 0; e.g. "),
    ({"max_iter": 2.5}, r"controller.max_iter must be an integer"),
    ({"tol": 0.0}, r"controller.tol must be positive, got 0.0; e.g. controller.tol=1e-08"),
    ({"tol": float("nan")}, r"controller.tol must be a finite number"),
    ({"solver_options": {"ipopt.tol": 1e-3}}, r"sets 'ipopt.tol': use controller.tol instead"),
    ({"solver_options": {"ipopt.no_such_option": 1}}, r"rejected by ipopt"),
    ({"linear_solver": "ma97"}, r"controller.linear_solver='ma97' does not work here \(IPOPT: Invalid_Option|crashed"),
    ({"linear_solver": "bogus"}, r"controller.linear_solver must be one of \['mumps', "),
    ({"jit": "yes"}, r"controller.jit must be true or false"),
    ({"gain": 3}, r"unknown key\(s\) \['gain'\] for controller 'clairvoyant'"),
])
def test_config_errors_are_one_line(change, match):
    sc = scenario_from_cfg(compose(SHORT))
    with pytest.raises(ControllerError, match=match) as e:
        build_clairvoyant({"name": "clairvoyant", "jit": False, **change}, sc)
    assert "\n" not in str(e.value)
