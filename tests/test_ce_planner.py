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
])
def test_bad_config_is_one_line(ovs, msg):
    cfg = compose(["controller=ce_ilqr", *ovs])
    with pytest.raises(ControllerError, match=msg) as e:
        controller_from_cfg(cfg, scenario_from_cfg(cfg))
    assert "\n" not in str(e.value)
