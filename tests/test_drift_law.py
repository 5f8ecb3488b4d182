"""The drift law (fipwc_cli/controllers/drift_law.py): its momentum observer, its reduction to the nonlinear law,
determinism, and one-line errors for bad config values."""

from __future__ import annotations

import numpy as np
import pytest

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers import drift_law
from fipwc_cli.controllers.nonlinear import NAMES
from fipwc_cli.errors import ControllerError
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

RUNS = np.arange(6)


def _pair(scenario: str, *overrides: str, seed: int = 1001, runs=RUNS):
    out = []
    for c in ("nonlinear", "drift_law"):
        cfg = compose([f"controller={c}", f"disturbance={scenario}", f"seed={seed}",
                       *(overrides if c == "drift_law" else ())])
        sc = scenario_from_cfg(cfg)
        ctrl = controller_from_cfg(cfg, sc)
        out.append(rollout(ctrl, sc, seed, runs, record=True))
    return out[0], out[1], ctrl


ZERO = [f"controller.{g}.{k}=0.0" for g in ("corrections", "drift_corrections") for k in NAMES] + [
    f"controller.{k}=0.0" for k in drift_law.SCALARS]


def test_with_zero_coefficients_it_is_the_nonlinear_law_to_the_bit():
    law, new, _ = _pair("paper", *ZERO)
    np.testing.assert_array_equal(new.trajectory["force"], law.trajectory["force"])
    np.testing.assert_array_equal(new.reward, law.reward)


def test_without_drift_mode_the_tuned_preset_is_the_nonlinear_law_to_the_bit():
    # w stays 0 when the dead zone is never passed, whatever the tuned coefficients
    law, new, ctrl = _pair("paper", "controller.drift_dead=100.0", "controller.drift_full=200.0")
    np.testing.assert_array_equal(new.reward, law.reward)
    assert np.all(ctrl.weight() == 0.0)


def test_the_tuned_preset_differs_from_the_law_with_the_drift():
    law, new, ctrl = _pair("paper")
    assert np.all(ctrl.weight() == 1.0)
    assert not np.array_equal(new.reward, law.reward)


def test_the_observer_tracks_the_drift_and_identifies_the_cart_damping():
    _, new, ctrl = _pair("paper", *ZERO, runs=np.arange(20))
    y_true = new.trajectory["disturbance"][:, -2, 0]  # the last call's estimate is of the sample before the last
    est = ctrl.estimates()
    y_hat, y_sd = est["y_zdot"]
    assert np.sqrt(np.mean((y_hat - y_true) ** 2)) < 0.02  # m/s; |y| itself is ~0.2 m/s by then
    beta = new.params["b1"] + new.params["b2"] + new.params["b3"]
    b_hat, b_sd = est["b1+b2+b3"]
    assert np.median(np.abs(b_hat - beta) / beta) < 0.05
    assert np.all(b_sd < np.sqrt(ctrl.obs.beta_var)) and np.all(y_sd > 0)


def test_the_momentum_identity_holds_on_the_engine_step():
    """r = p(x_{k+1}) - p(x_k) - F dt equals -β Δz + M y (the observer's model) to the engine's precision."""
    cfg = compose(["controller=nonlinear", "disturbance=paper", "seed=1001"])
    sc = scenario_from_cfg(cfg)
    res = rollout(controller_from_cfg(cfg, sc), sc, 1001, RUNS, record=True)
    o = drift_law.observer_for(sc, 1e-4)
    x, F, y = res.trajectory["x"], res.trajectory["force"], res.trajectory["disturbance"][..., 0]
    p = o.momentum(x.reshape(-1, 6)).reshape(x.shape[:2])
    r = p[:, 1:] - p[:, :-1] - F * o.dt
    beta = (res.params["b1"] + res.params["b2"] + res.params["b3"])[:, None]
    model = -beta * (x[:, 1:, 0] - x[:, :-1, 0]) + (o.m_c + o.m_b + o.m_t) * y
    # the neglected link damping (b₁, b₂ ~ 1e-3 N·s/m) and angular OU channels: ~1e-4 against a signal ~1e-2..1e-1
    assert np.abs(r - model).max() < 5e-4 < 2e-2 < np.abs(r).max()


def test_a_run_gives_the_same_bits_in_any_chunk():
    cfg = compose(["controller=drift_law", "disturbance=paper", "seed=1001"])
    sc = scenario_from_cfg(cfg)
    whole = rollout(controller_from_cfg(cfg, sc), sc, 1001, RUNS)
    part = rollout(controller_from_cfg(cfg, sc), sc, 1001, RUNS[3:])
    again = rollout(controller_from_cfg(cfg, sc), sc, 1001, RUNS)
    np.testing.assert_array_equal(whole.reward[3:], part.reward)
    np.testing.assert_array_equal(whole.reward, again.reward)


def test_a_population_row_is_the_preset_with_those_coefficients():
    cfg = compose(["controller=drift_law", "disturbance=paper"])
    sc = scenario_from_cfg(cfg)
    conf = {"name": "drift_law"}
    preset = controller_from_cfg(cfg, sc)
    rows = np.stack([np.zeros(len(drift_law.TUNED)), drift_law.tuned_row(drift_law.checked(
        {k: v for k, v in vars_of(cfg).items() if k != "name"}))])
    pop = drift_law.build(conf, sc, tuned=np.repeat(rows, 3, axis=0))
    from fipwc_cli.disturbances import draw_runs
    pxi, oxi = draw_runs(0, np.arange(3), sc.sim.steps)
    r = rollout(pop, sc, 0, np.arange(6), draws=(np.tile(pxi, (2, 1)), np.tile(oxi, (2, 1, 1)))).reward
    np.testing.assert_array_equal(r[3:], rollout(preset, sc, 0, np.arange(3)).reward)


def vars_of(cfg) -> dict:
    from omegaconf import OmegaConf
    return OmegaConf.to_container(cfg.controller, resolve=True)


@pytest.mark.parametrize(("override", "match"), [
    ("controller.drift_full=0.001", r"controller\.drift_full must exceed controller\.drift_dead"),
    ("controller.drift_dead=-1.0", r"controller\.drift_dead must be positive"),
    ("controller.meas_std=0.0", r"controller\.meas_std must be positive"),
])
def test_bad_values_are_one_line_errors(override, match):
    cfg = compose(["controller=drift_law", override])
    with pytest.raises(ControllerError, match=match) as e:
        controller_from_cfg(cfg, scenario_from_cfg(cfg))
    assert "\n" not in str(e.value)


def test_bad_coefficient_sets_and_keys_are_one_line_errors():
    sc = scenario_from_cfg(compose(["controller=drift_law"]))
    with pytest.raises(ControllerError, match=r"corrections must give exactly .*missing \['z'\]") as e:
        drift_law.build({"name": "drift_law", "corrections": {k: 0.0 for k in NAMES if k != "z"}}, sc)
    assert "\n" not in str(e.value)
    with pytest.raises(ControllerError, match=r"unknown key\(s\) \['gain'\]"):
        drift_law.build({"name": "drift_law", "gain": 1.0}, sc)
    with pytest.raises(ControllerError, match=r"controller\.base_params must give exactly"):
        drift_law.build({"name": "drift_law", "base_params": {"z": 1.0}}, sc)
    for conf, key in (({"coast_velocity": float("nan")}, "coast_velocity"),
                      ({"corrections": {**{k: 0.0 for k in NAMES}, "z": float("inf")}}, r"corrections\.z")):
        with pytest.raises(ControllerError, match=rf"controller\.{key} must be a finite number") as e:
            drift_law.build({"name": "drift_law", **conf}, sc)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="tuned coefficients must be 26 finite values"):
        drift_law.build({"name": "drift_law"}, sc, tuned=np.zeros((2, 13)))
