"""The distilled planner (controller=ce_student): it reproduces the experiment's seed-0 rewards bit for bit, gives
each run the same bits in any chunk, keeps the planner's handover, is identified by its nets' content, and refuses
a missing, corrupt or malformed model file in one line."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers.ce_student import FORCE_SCALE, N_INPUTS, SHIPPED
from fipwc_cli.errors import ControllerError
from fipwc_cli.results.identity import identity, identity_hash
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

# docs/experiments/distil_eval.log: the ensemble of distil_anchor.py's rounds 8-10 (torch nets, EngineNet) on seed 0,
# runs 0-19, with d_ż (run 15 is handed to the drift law after 20 steps).
SEED0_RUNS_0_19 = [
    -294.6736368318144, -214.6337621774497, -198.57096662494286, -193.32247637186543, -206.81779475079387,
    -333.98969667832523, -284.8838952395053, -179.89577936995133, -205.03558042995445, -222.78742750764226,
    -356.9416231632513, -188.64019623218573, -315.0359741333561, -25.605648373920797, -163.06177695175197,
    -320.7323725973532, -88.78055873261545, -335.82193582171817, -237.51863378794954, -211.6319610845363]


def _student(*ovs, seed=0):
    cfg = compose(["controller=ce_student", "disturbance=paper", f"seed={seed}", *ovs])
    sc = scenario_from_cfg(cfg)
    return controller_from_cfg(cfg, sc), sc, cfg


@pytest.mark.e2e
def test_it_reproduces_the_experiments_rewards_on_seed_0_bit_for_bit():
    """The shipped file, loaded without torch, through the engine in one chunk of 20 (the experiment used 500):
    the same rewards as the torch nets it was exported from. A changed input, weight or step would move them."""
    ctrl, sc, _ = _student()
    r = rollout(ctrl, sc, 0, np.arange(20))
    np.testing.assert_array_equal(r.reward, SEED0_RUNS_0_19)
    law = ctrl.run_stats()["law_steps"]
    assert law[15] == 980 and np.all(np.delete(law, 15) == 0), law
    assert np.all(r.solver_failures == 0) and np.all(r.solver_iterations == 0)


def test_run_i_gives_the_same_bits_in_any_chunk():
    ctrl, sc, _ = _student("sim.duration=0.4")
    runs = np.arange(4)
    whole = rollout(ctrl, sc, 0, runs).reward
    parts = np.concatenate([rollout(ctrl, sc, 0, runs[i:i + 1]).reward for i in range(4)])
    np.testing.assert_array_equal(parts, whole)


def test_the_force_is_the_mean_of_the_nets_times_20_newtons():
    """One step, by hand from the inputs the nets were given: 20 N times the mean of each net's tanh output on the
    standardised inputs (float64); the inputs are the state, its angles' sines and cosines, ..., k / steps = 0 and
    a last force of 0."""
    ctrl, sc, _ = _student()
    nets, seen = ctrl.nets, []
    ctrl.nets = lambda f: (seen.append(f), nets(f))[1]
    assert len(nets.nets) == 3
    x = np.array([[0.1, -0.2, 0.05, 0.3, -0.04, 0.1], [2.0, 1.0, -0.3, 0.0, 0.2, -1.0]])
    ctrl.bind_plant(sc.uncertainty.apply(sc.plant, np.zeros((2, 5))))
    ctrl.reset(2)
    u = ctrl(x)
    assert not hasattr(ctrl, "X")  # it never plans: no plan arrays (288 MB a chunk of 1,000 runs)
    (f,) = seen
    assert f.shape == (2, N_INPUTS) and f.dtype == np.float32
    np.testing.assert_array_equal(f[:, :6], x.astype(np.float32))
    np.testing.assert_array_equal(f[:, 6:10], np.float32(np.c_[np.sin(x[:, 2]), np.cos(x[:, 2]), np.sin(x[:, 4]),
                                                                np.cos(x[:, 4])]))
    assert np.all(f[:, 17:19] == 0)
    by_hand = []
    for mu, sd, mlp in nets.nets:
        h = (f.astype(np.float64) - mu) / sd
        for W, b in mlp.layers:
            h = np.tanh(h @ W[0] + b[0])
        by_hand.append(h[:, 0])
    np.testing.assert_allclose(u, FORCE_SCALE * np.mean(by_hand, axis=0), rtol=1e-12, atol=1e-12)
    assert np.all(np.abs(u) < FORCE_SCALE)


def test_a_run_neither_model_predicts_gets_the_drift_laws_force():
    """With an impossible model-error threshold every run is handed over from step 1 (step 0 has no error yet)."""
    ctrl, sc, _ = _student("sim.duration=0.3")
    ctrl.emax = 1e-12
    rollout(ctrl, sc, 0, np.arange(2))
    np.testing.assert_array_equal(ctrl.run_stats()["law_steps"], [29, 29])


def test_the_study_is_identified_by_the_nets_content_not_their_path(tmp_path):
    copy = tmp_path / "copy.npz"
    shutil.copy(SHIPPED, copy)
    _, _, shipped = _student()
    _, _, copied = _student(f"controller.path={copy}")
    assert identity_hash(identity(shipped)) == identity_hash(identity(copied))
    z = dict(np.load(copy))
    z["0/f.4.bias"] = z["0/f.4.bias"] + np.float32(1e-3)
    np.savez(copy, **z)
    assert identity_hash(identity(shipped)) != identity_hash(identity(compose(
        ["controller=ce_student", "disturbance=paper", f"controller.path={copy}"])))


def _write(tmp_path, change):
    z = dict(np.load(SHIPPED))
    change(z)
    p = tmp_path / "bad.npz"
    np.savez(p, **z)
    return p


@pytest.mark.parametrize("change, msg", [
    (lambda z: z.__setitem__("1/f.2.weight", z["1/f.2.weight"] * np.nan), "net 1 has non-finite weights"),
    (lambda z: z.__setitem__("0/sd", -z["0/sd"]), "a standard deviation ≤ 0"),
    (lambda z: z.__setitem__("2/f.0.weight", z["2/f.0.weight"][:, :19]), "a student maps 20 inputs to 1 output"),
    (lambda z: z.pop("0/mu"), "net 0 has no 'mu'"),
    (lambda z: z.update({"x/mu": z["0/mu"]}), "no nets named 0/, 1/, ..."),
], ids=["nan", "sd", "shape", "missing", "names"])
def test_a_malformed_file_is_one_line_naming_it(tmp_path, change, msg):
    p = _write(tmp_path, change)
    with pytest.raises(ControllerError, match=r"controller=ce_student: '.*bad\.npz' is not a student file") as e:
        _student(f"controller.path={p}")
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_a_missing_or_corrupt_file_is_one_line(tmp_path):
    with pytest.raises(ControllerError, match=r"model file '.*nope\.npz' not found; pass controller\.path=PATH"):
        _student(f"controller.path={tmp_path / 'nope.npz'}")
    bad = tmp_path / "junk.npz"
    bad.write_bytes(b"PK\x03\x04" + b"\x00" * 40)
    with pytest.raises(ControllerError, match=r"is not a student file \(BadZipFile") as e:
        _student(f"controller.path={bad}")
    assert "\n" not in str(e.value)
