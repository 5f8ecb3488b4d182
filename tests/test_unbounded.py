"""No actuator limit (``sim.F_max: null``, ``sim=unbounded``): accepted everywhere, never clips, saturates nothing."""

import dataclasses
import math

import numpy as np
import pandas
import pytest

from fipwc_cli import builders as B
from fipwc_cli import config as C
from fipwc_cli.controllers.action import ActionMap
from fipwc_cli.controllers.linear import PDGains, pd
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.env import FIPWCEnv
from fipwc_cli.model.params import DEFAULT_ACTION_SCALE, PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec
from fipwc_cli.validate import check_config, compose
from tests.helpers import PredictorAdapter

# Large gains: the requested force is far beyond 20 N, and runs diverge, yet |u| <= Σ|gains| · 1e9 < 1e12
# (a live state never exceeds the 1e9 bound, and a diverged run keeps its last good state).
BIG = PDGains(kp_phi=400.0, kd_phi=20.0, kp_theta=50.0, kd_theta=10.0, kp_z=-60.0, kd_z=-40.0)


def scenario(F_max, duration=2.0):
    return Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=duration, F_max=F_max),
                    RewardSpec())


def test_sim_params_accept_none_as_no_limit():
    s = SimParams(F_max=None)
    assert s.F_max is None and s.action_scale == DEFAULT_ACTION_SCALE == 20.0
    assert SimParams(F_max=16.0).action_scale == 16.0 and SimParams().F_max == 20.0


@pytest.mark.parametrize("value", [0.0, -5.0, math.nan, math.inf, "20"])
def test_bad_limits_name_the_fix(value):
    with pytest.raises(ValueError, match=r"sim\.F_max must be a positive finite number.*sim=unbounded"):
        SimParams(F_max=value)


def test_no_limit_never_clips_and_equals_a_huge_limit_bit_for_bit():
    runs = np.arange(48)
    free = rollout(pd(BIG), scenario(None), 0, runs, record=True)
    huge = rollout(pd(BIG), scenario(1e12), 0, runs, record=True)
    for f in dataclasses.fields(free):
        a, b = getattr(free, f.name), getattr(huge, f.name)
        if isinstance(a, dict):
            assert a.keys() == b.keys()
            for k in a:
                assert np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes(), (f.name, k)
        else:
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), f.name
    assert free.max_abs_force.max() > 1e3  # the limit really was lifted
    assert not free.saturated_frac.any()
    bounded = rollout(pd(BIG), scenario(20.0), 0, runs)
    assert bounded.max_abs_force.max() == 20.0 and bounded.saturated_frac.max() > 0.5
    assert not np.array_equal(bounded.reward, free.reward)


def test_env_without_limit_scales_and_does_not_clip():
    env = FIPWCEnv(sim=SimParams(F_max=None))
    env.reset(seed=0, options={"run": 0})
    for a, want in ((0.5, 10.0), (3.0, 60.0), (-7.0, -140.0)):
        *_, info = env.step(np.array([a], dtype=np.float32))
        assert info["force"] == want and info["saturated"] is False
    bounded = FIPWCEnv(sim=SimParams(F_max=20.0))
    bounded.reset(seed=0, options={"run": 0})
    *_, info = bounded.step(np.array([3.0], dtype=np.float32))
    assert info["force"] == 20.0 and info["saturated"]


def test_env_and_batch_agree_without_limit():
    """The env driven by the adapter's unclipped actions u / 20 N replays the batch engine's run."""
    sc = scenario(None, duration=0.5)
    ctrl = pd(PDGains(kp_phi=64.0, kd_phi=2.0))
    res = rollout(ctrl, sc, 3, np.array([5]))
    env = FIPWCEnv(plant=sc.plant, disturbance=sc.disturbance, uncertainty=sc.uncertainty, sim=sc.sim)
    env.reset(seed=3, options={"run": 5})
    ad, total = PredictorAdapter(ctrl, None), 0.0
    for _ in range(sc.sim.steps):
        u = ctrl(env.state[None])[0]
        a, _ = ad.predict(env.state)
        assert float(a[0]) == pytest.approx(u / 20.0, rel=1e-6)
        _, r, term, trunc, _ = env.step(np.array([u / 20.0]))  # float64: F = (u / 20) · 20 N ≈ u to the last bit
        total += r
        if term or trunc:
            break
    assert total == pytest.approx(res.reward[0], rel=1e-9)


def test_action_map_keeps_the_policy_bound_and_falls_back_to_20_newtons():
    x, a = np.zeros((3, 6)), np.array([-1.0, 0.5, 1.0])

    free, lim16 = SimParams(F_max=None), SimParams(F_max=16.0)
    np.testing.assert_array_equal(ActionMap(scale=7.0).function(free)(x, a), 7.0 * a)
    np.testing.assert_array_equal(ActionMap(scale=7.0).function(lim16)(x, a), 7.0 * a)
    np.testing.assert_array_equal(ActionMap().function(lim16)(x, a), 16.0 * a)  # old model
    np.testing.assert_array_equal(ActionMap().function(free)(x, a), 20.0 * a)  # old model, no limit


@pytest.mark.parametrize("name", ["ddpg", "best"])
def test_shipped_policies_evaluate_without_limit(name):
    """A shipped policy runs with no limit and applies its own action map unclipped: bit for bit what it does
    under a limit it never reaches (1e12 N). A model that records no bound (old ones) acts as a · 20 N,
    exactly its forces at F_max = 20 N."""
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.controllers.policy import SHIPPED_DIR, load_sb3_model, model_inputs

    if not (SHIPPED_DIR / name / "model.zip").is_file():
        pytest.skip(f"no shipped policy {name!r}")
    amap = model_inputs(load_sb3_model(f"shipped:{name}")[0])[1]
    cfg = compose([f"controller={name}", "sim=unbounded", "sim.duration=0.3"])
    sc = scenario_from_cfg(cfg)
    assert sc.sim.F_max is None
    res = rollout(controller_from_cfg(cfg, sc), sc, 0, np.arange(6))
    assert np.isfinite(res.reward).all() and not res.saturated_frac.any()
    old = amap.base is None and amap.scale is None
    limit = 20.0 if old else 1e12
    lim = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, F_max=limit))
    same = rollout(controller_from_cfg(cfg, lim), lim, 0, np.arange(6))
    assert res.reward.tobytes() == same.reward.tobytes()
    if old:
        assert res.max_abs_force.max() <= 20.0


def test_unbounded_preset_is_paper_without_a_limit():
    cfg, paper = compose(["sim=unbounded"]), compose([])
    assert cfg.sim.F_max is None and B.build_sim(cfg).F_max is None
    assert {k: v for k, v in cfg.sim.items() if k != "F_max"} == {k: v for k, v in paper.sim.items() if k != "F_max"}
    assert C.scenario_name(cfg) == "paper+unbounded" and C.scenario_name(paper) == "paper"
    assert compose(["sim.F_max=null"]).sim.F_max is None


@pytest.mark.parametrize("command, extra", [("mc", ["controller=pd_textbook"]), ("simulate", []),
                                            ("evaluate", ["controller=ddpg"]),
                                            ("compare", ["compare.controllers=[pd,zero,lqr,nonlinear,ddpg]"]),
                                            ("train", [])])
def test_every_command_accepts_no_limit(command, extra, tmp_path):
    cfg = compose(["sim=unbounded", f"mc.studies_dir={tmp_path}/s", f"train.out_dir={tmp_path}/m", *extra])
    check_config(command, cfg)


def test_cli_mc_and_simulate_without_limit(in_process, tmp_path):
    # in-process (tests/conftest.in_process): the commands' handling of no limit, not process behaviour
    code, _, err = in_process("mc", "--runs", "5", "--no-progress", "sim=unbounded", "sim.duration=0.3",
                              "controller=pd_textbook", "threads=1", "mc.bootstrap=10")
    assert code == 0, err
    (res,) = list((tmp_path / "outputs" / "studies").glob("pd_textbook-paper+unbounded-*/results.parquet"))
    df = pandas.read_parquet(res)
    assert len(df) == 5 and (df["saturated_frac"] == 0).all()
    code, _, err = in_process("simulate", "sim=unbounded", "sim.duration=0.3", "controller=pd_textbook", "threads=1")
    assert code == 0, err
    (traj,) = list((tmp_path / "outputs" / "simulate").rglob("trajectory.parquet"))
    assert len(pandas.read_parquet(traj)) == 31


def test_a_plain_policy_trained_without_limit_records_20_N_per_unit_action(tmp_path):
    """With sim.F_max=null a plain (non-residual) policy's unit action is 20 N, recorded in its action map,
    and the training config passes the pre-run checks."""
    from fipwc_cli.builders import action_map

    cfg = compose(["sim=unbounded", "agent.residual.base=null", f"train.out_dir={tmp_path}/m"])
    check_config("train", cfg)
    assert action_map(cfg).to_dict() == {"base": None, "scale": 20.0}
    bounded = compose(["sim.F_max=12", "agent.residual.base=null", f"train.out_dir={tmp_path}/m"])
    assert action_map(bounded).scale == 12.0
