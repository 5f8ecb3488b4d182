"""The CE iLQR planner (controller=ce_ilqr): it beats the drift law on tuning runs with d_ż, gives each run the same
bits in any chunk, reports its solver columns, and refuses bad config in one line."""

from __future__ import annotations

import numpy as np
import pytest

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.errors import ControllerError
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose


def _run(controller, runs, *ovs, seed=1000, chunks=None):
    cfg = compose([f"controller={controller}", "disturbance=paper", f"seed={seed}", *ovs])
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    if chunks is None:
        return rollout(ctrl, sc, seed, runs), ctrl
    return [rollout(ctrl, sc, seed, runs[i:i + chunks]) for i in range(0, len(runs), chunks)], ctrl


def test_it_beats_the_drift_law_with_the_drift_on_tuning_runs():
    """Runs 0-2 of tuning seed 1000, full episodes: the planner on the identified plant scores far above the drift
    law (measured: −180.9 against −213.3), and the engine's solver columns carry its iterations and seconds."""
    runs = np.arange(3)
    plan, ctrl = _run("ce_ilqr", runs)
    law, _ = _run("drift_law", runs)
    assert plan.reward.mean() > law.reward.mean() + 20, (plan.reward, law.reward)
    st = ctrl.run_stats()
    np.testing.assert_array_equal(plan.solver_iterations, st["solver_iterations"])
    assert np.all(st["replans"] == 100) and np.all(plan.solver_iterations > 100) and np.all(plan.solve_time_s > 0)
    assert np.all(plan.solver_failures == 0) and np.all(plan.solver_status == 0)


def test_a_run_whose_filter_runs_away_is_handed_to_the_drift_law_instead_of_spun():
    """Tuning seed 1003, run 294 (k2 = 0.06 N/m): the adaptive filter's estimate runs away (k1 ≈ 900 N/m), so
    neither it nor the prior mean predicts the link rates. With the model-error guard the drift law takes the run
    and it scores as the drift law does (measured −266.0 against −267.8); without the guard the plan spins the
    links (measured −1,406; −4,210 with only the clipping, −45,856 with nothing)."""
    runs = np.array([294])
    guarded, ctrl = _run("ce_ilqr", runs, seed=1003)
    law, _ = _run("drift_law", runs, seed=1003)
    unguarded, _ = _run("ce_ilqr", runs, "controller.model_error_max=null", seed=1003)
    assert abs(guarded.reward[0] - law.reward[0]) < 5, (guarded.reward, law.reward)
    assert ctrl.run_stats()["law_steps"][0] > 500
    assert unguarded.reward[0] < law.reward[0] - 300, unguarded.reward


def test_the_guard_acts_only_where_both_models_predict_badly():
    """With an impossible threshold the drift law takes the run at step 1 (step 0 has no error yet); with none,
    never."""
    runs = np.arange(2)
    _, always = _run("ce_ilqr", runs, "sim.duration=0.3", "controller.model_error_max=1e-12")
    _, never = _run("ce_ilqr", runs, "sim.duration=0.3", "controller.model_error_max=null")
    np.testing.assert_array_equal(always.run_stats()["law_steps"], [29, 29])
    np.testing.assert_array_equal(never.run_stats()["law_steps"], [0, 0])


@pytest.mark.parametrize("ovs", [[], ["controller.plant=true", "controller.label=ce_oracle", "controller.horizon=30"]],
                         ids=["adaptive", "oracle-capped-horizon"])
def test_run_i_gives_the_same_bits_in_any_chunk(ovs):
    runs = np.arange(3)
    whole, _ = _run("ce_ilqr", runs, "sim.duration=0.5", *ovs)
    parts, _ = _run("ce_ilqr", runs, "sim.duration=0.5", *ovs, chunks=1)
    np.testing.assert_array_equal(np.concatenate([p.reward for p in parts]), whole.reward)
    np.testing.assert_array_equal(np.concatenate([p.solver_iterations for p in parts]), whole.solver_iterations)


@pytest.mark.parametrize("ovs, msg", [
    (["controller.plant=true"], r"controller.plant=true is an oracle .* its label must say so"),
    (["controller.plant=nominal"], r"controller.plant must be one of \['adaptive', 'true'\], got 'nominal'"),
    (["controller.horizon=0"], r"controller.horizon must be an integer ≥ 1 \(steps\), got 0; e.g. controller.horizon="),
    (["controller.replan=0"], r"controller.replan must be an integer ≥ 1, got 0"),
    (["controller.iterations=-1"], r"controller.iterations must be an integer ≥ 1, got -1"),
    (["controller.estimate_sigmas=0"], r"controller.estimate_sigmas must be positive, got 0"),
    (["controller.error_memory=1.0"], r"controller.error_memory must be in \[0, 1\), got 1.0"),
    (["controller.model_error_max=nan"], r"controller.model_error_max must be a finite number, got nan"),
])
def test_bad_config_is_one_line(ovs, msg):
    cfg = compose(["controller=ce_ilqr", *ovs])
    with pytest.raises(ControllerError, match=msg) as e:
        controller_from_cfg(cfg, scenario_from_cfg(cfg))
    assert "\n" not in str(e.value)
