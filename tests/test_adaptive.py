"""controller=adaptive: the Riccati solver, the design model, the identification filter, per-run state,
chunk-size independence, the handover, the config and its errors (fipwc_cli/controllers/adaptive.py, ekf.py,
riccati.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
import yaml

from fipwc_cli.controllers.adaptive import AdaptiveConf, AdaptiveController, build_adaptive, folded_normal_moments
from fipwc_cli.controllers.ekf import FilterParams, predict
from fipwc_cli.controllers.nonlinear import NAMES, NonlinearLaw
from fipwc_cli.controllers.nonlinear import shipped_params as shipped_nonlinear_params
from fipwc_cli.controllers.riccati import DesignParams, dare_sda, design_gains, discrete_model
from fipwc_cli.disturbances import OUDisturbance, Uncertainty, draw_runs
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.dynamics import m_phi_of
from fipwc_cli.model.linearize import linearize, open_loop_stable
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario, variant
from fipwc_cli.transition import RewardSpec

REPO = Path(__file__).resolve().parents[1]
PLANT = PlantParams()
PC = np.array([PLANT.m_t, PLANT.m_b, PLANT.m_c, PLANT.L, PLANT.g, m_phi_of(PLANT), 0.01])
QW = np.array(RewardSpec().weights)


def scenario(duration: float = 1.0, name: str = "no_zdot") -> Scenario:
    sc = Scenario(PLANT, OUDisturbance(), Uncertainty(), SimParams(duration=duration), RewardSpec())
    return variant(sc, name)


def theta_of(p: PlantParams) -> np.ndarray:
    return np.array([float(getattr(p, n)) for n in UNCERTAIN])


# ------------------------------------------------------------------ Riccati solver and design model
@pytest.mark.parametrize("n", [3, 6, 9])
def test_doubling_riccati_matches_scipy_on_random_systems(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n)) * 0.6
    B = rng.normal(size=n)
    Q = np.diag(rng.uniform(0.1, 2.0, n))
    R = 0.3
    P, K, it = dare_sda(A, B, Q, R)
    Ps = sl.solve_discrete_are(A, B[:, None], Q, np.array([[R]]))
    Ks = (B @ Ps @ A) / (R + B @ Ps @ B)
    assert it > 0
    np.testing.assert_allclose(P, Ps, rtol=1e-8, atol=1e-10 * np.abs(Ps).max())
    np.testing.assert_allclose(K, Ks, rtol=1e-8, atol=1e-10 * np.abs(Ks).max())
    assert np.max(np.abs(np.linalg.eigvals(A - np.outer(B, K)))) < 1.0  # stabilising


def test_design_model_is_the_rk4_map_of_the_linearisation():
    """The RK4 step of ẋ = Ax + BF is Ad = Σ_{j≤4} (hA)^j/j!, Bd = h Σ_{j≤3} (hA)^j/(j+1)! B: the design model
    (central differences through rk4_one) must equal it with A, B from model.linearize."""
    h = 0.01
    for th in ([2.0, 8.0, 0.001, 0.001, 12.0], [0.3, 1.1, 0.004, 0.0002, 0.7]):
        p = PLANT.replace(**dict(zip(UNCERTAIN, th, strict=True)))
        A, B = linearize(p)
        hA = h * A
        terms = [np.eye(6)]
        for j in range(1, 5):
            terms.append(terms[-1] @ hA / j)
        Ad_ref = sum(terms)
        Bd_ref = h * sum(terms[j] / (j + 1) for j in range(4)) @ B[:, 0]
        Ad, Bd = discrete_model(np.array(th), PC)
        np.testing.assert_allclose(Ad, Ad_ref, atol=1e-8)
        np.testing.assert_allclose(Bd, Bd_ref, rtol=1e-6, atol=1e-10)


@pytest.mark.parametrize("th", [[2.0, 8.0, 0.001, 0.001, 12.0], [0.3, 8.0, 0.001, 0.001, 12.0],
                                [2.0, 1.2, 0.002, 0.0005, 0.5]])
def test_design_gain_matches_scipy_dare_on_plants(th):
    """Without feed-forward the gain is scipy's DLQR on the same discrete model; it is close to the shipped
    ZOH design (lqr_gain) and it stabilises the model, open-loop-unstable draws included."""
    from fipwc_cli.controllers.linear import lqr_gain

    Ad, Bd = discrete_model(np.array(th), PC)
    K, its = design_gains(np.array([th]), DesignParams(PC, np.zeros(3), QW, 0.1, False, 1e-12, 80))
    Ps = sl.solve_discrete_are(Ad, Bd[:, None], np.diag(QW), np.array([[0.1]]))
    Ks = (Bd @ Ps @ Ad) / (0.1 + Bd @ Ps @ Bd)
    assert its[0] > 0
    np.testing.assert_allclose(K[0, :6], Ks, rtol=1e-7, atol=1e-9)
    assert np.all(K[0, 6:] == 0.0)
    Kc = lqr_gain(PLANT.replace(**dict(zip(UNCERTAIN, th, strict=True))), 0.01, np.diag(QW), 0.1)[0]
    np.testing.assert_allclose(K[0, :6], Kc, rtol=5e-3, atol=1e-3)  # RK4 map vs exact ZOH: O((h·66/s)^5)
    assert np.max(np.abs(np.linalg.eigvals(Ad - np.outer(Bd, K[0, :6])))) < 1.0


def test_feedforward_design_matches_scipy_on_the_augmented_model():
    th = np.array([0.5, 3.0, 0.001, 0.001, 5.0])
    a = np.array([0.9999, 0.9048, 0.9048])
    Ad, Bd = discrete_model(th, PC)
    A = np.zeros((9, 9))
    A[:6, :6] = Ad
    A[6:, 6:] = np.diag(a)
    A[[1, 3, 5], [6, 7, 8]] = a
    B = np.r_[Bd, np.zeros(3)]
    Q = np.diag(np.r_[QW, np.zeros(3)])
    Ps = sl.solve_discrete_are(A, B[:, None], Q, np.array([[0.1]]))
    Ks = (B @ Ps @ A) / (0.1 + B @ Ps @ B)
    K, its = design_gains(th[None], DesignParams(PC, a, QW, 0.1, True, 1e-12, 80))
    assert its[0] > 0
    np.testing.assert_allclose(K[0], Ks, rtol=1e-6, atol=1e-8)


# ------------------------------------------------------------------ the prior
def test_prior_is_the_folded_normals_moments():
    rng = np.random.default_rng(0)
    draws = np.abs(rng.normal(2.0, 1.0, 400_000))
    m, s = folded_normal_moments(2.0, 1.0)
    assert m == pytest.approx(draws.mean(), abs=5e-3) and s == pytest.approx(draws.std(), abs=5e-3)
    ctrl = build_adaptive({"name": "adaptive"}, scenario())
    est = ctrl.estimates()
    for j, nm in enumerate(UNCERTAIN):
        nom = PLANT.nominal_of(nm)
        assert est[nm][0][0] == pytest.approx(folded_normal_moments(nom, 0.5 * nom)[0], rel=1e-12)
        assert est[nm][1][0] == pytest.approx(folded_normal_moments(nom, 0.5 * nom)[1], rel=1e-12)
        assert ctrl.nominal[j] == nom


# ------------------------------------------------------------------ the filter identifies the plant
def test_one_predict_step_matches_an_independent_computation():
    """The filter's prediction (ekf._predict, the code the kernel runs) against numpy: s̄ = [η, on·(a ŷ + c)],
    P̄ = F P Fᵀ + Q_p with F = diag(1₅, on·a) and Q_p = diag(walk²·1₅, on·s²). The OU noise enters as the
    variance s², not the std s (here s ≈ 1e-3 to 1e-2, so s in place of s² is 100 to 1000 times too large)."""
    rng = np.random.default_rng(7)
    ou = np.stack(OUDisturbance().coefficients(0.01))  # rows a, c, s, on
    ou[3] = [1.0, 1.0, 0.0]  # one channel off: its prediction is 0 with no variance
    ou[1] = [1e-4, -2e-4, 3e-4]
    assert np.all(ou[2] > 1e-4) and np.all(ou[2] < 0.1)
    walk = 0.03
    fp = FilterParams(np.ones(5), np.ones(5), np.full(5, -1e9), np.ascontiguousarray(ou), walk**2, np.ones(6), 1e-4,
                      1, PC)
    L = rng.normal(size=(8, 8))
    P = L @ L.T / 8 + np.eye(8)
    eta, yhat = rng.normal(size=5), rng.normal(scale=0.01, size=3)
    s, Pp = predict(eta, yhat, P, fp)
    a, c, sig, on = ou
    f = np.r_[np.ones(5), on * a]
    np.testing.assert_allclose(s, np.r_[eta, on * (a * yhat + c)], rtol=1e-15, atol=0)
    expected = np.diag(f) @ P @ np.diag(f) + np.diag(np.r_[np.full(5, walk**2), on * sig**2])
    np.testing.assert_allclose(Pp, expected, rtol=1e-13, atol=0)
    assert Pp[7, 7] == 0.0 and np.all(Pp[7] == 0.0)


def test_filter_error_shrinks_and_its_bands_cover_the_truth():
    """On known plants (12 drawn runs) the estimates converge to the truth within 1 s and the filter's
    ±3σ band covers the truth: a wrong measurement model (sign, timing of the OU sample, applied force)
    breaks one or the other."""
    sc = scenario(1.0)
    ctrl = build_adaptive({"name": "adaptive", "schedule": [999]}, sc)  # identification only: no redesign
    ctrl.record = True
    runs = np.arange(12)
    res = rollout(ctrl, sc, 1000, runs)
    truth = np.stack([res.params[n] for n in UNCERTAIN], -1)
    th = np.array(ctrl.history["theta"])  # (steps, N, 5)
    sd = np.array(ctrl.history["std"])
    rel = np.abs(th - truth) / ctrl.nominal
    assert np.all(np.median(rel[0], 0) > 0.1)  # the prior is far off
    assert np.all(np.median(rel[-1], 0) < 1e-3)
    assert np.all(np.median(rel[-1], 0) < 0.01 * np.median(rel[0], 0))
    assert np.all(sd[-1] < 0.05 * sd[0])
    z = np.abs(th[-1] - truth) / sd[-1]
    assert (z < 3).mean() > 0.9


def test_filter_uses_the_applied_saturated_force():
    """With a tight force limit the requested force is clipped most steps; the filter must use the applied
    force (its estimates still converge)."""
    sc = dataclasses.replace(scenario(1.0), sim=SimParams(duration=1.0, F_max=0.02))
    ctrl = build_adaptive({"name": "adaptive", "schedule": [999]}, sc)
    res = rollout(ctrl, sc, 1000, np.arange(8))
    assert res.saturated_frac.mean() > 0.3
    truth = np.stack([res.params[n] for n in UNCERTAIN], -1)
    est = np.stack([ctrl.estimates()[n][0] for n in UNCERTAIN], -1)
    assert np.all(np.median(np.abs(est - truth) / ctrl.nominal, 0) < 1e-3)


def test_filter_tracks_the_ou_samples():
    """ŷ (the filter's OU samples) equals the disturbance that the engine recorded once θ is identified."""
    sc = scenario(0.5, "paper")
    ctrl = build_adaptive({"name": "adaptive", "schedule": [999], "drift_handover": None}, sc)
    ctrl.record = True
    res = rollout(ctrl, sc, 1000, np.arange(4), record=True)
    yhat = np.array(ctrl.history["yhat"])  # at call k: the sample added after step k-1
    d = res.trajectory["disturbance"]  # (N, steps, 3)
    np.testing.assert_allclose(yhat[30:, :, :].transpose(1, 0, 2), d[:, 29:-1, :], atol=2e-5)


# ------------------------------------------------------------------ control: it beats the memoryless law
def test_adaptive_beats_nonlinear_without_cart_drift():
    """On seed 1000 (the tuning seed), 60 runs of 10 s without d_ż: lower cost than the nonlinear law in
    total and on the open-loop-unstable draws, and better in most runs."""
    sc = scenario(10.0)
    runs = np.arange(60)
    ad = rollout(build_adaptive({"name": "adaptive"}, sc), sc, 1000, runs).reward
    nl = rollout(NonlinearLaw([shipped_nonlinear_params()[k] for k in NAMES]), sc, 1000, runs).reward
    p = sc.uncertainty.apply(sc.plant, draw_runs(1000, runs, 1)[0])
    unstable = ~open_loop_stable(p)
    assert unstable.sum() >= 3
    assert ad.mean() > 0.5 * nl.mean()
    assert ad[unstable].mean() > 0.5 * nl[unstable].mean()
    assert (ad >= nl).mean() > 0.8


def _tip_mode_controllability(k1: float, k2: float = 8.0) -> float:
    """PBH measure |wᵀB| / |w| of the linearised plant's slowest non-cart mode (w its left eigenvector)."""
    A, B = (np.asarray(m) for m in linearize(dataclasses.replace(PLANT, k1=np.array([k1]), k2=np.array([k2]))))
    A, B = A.reshape(6, 6), B.reshape(6, 1)
    ev, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    ctr = np.abs(W @ B).ravel() / np.linalg.norm(W, axis=1)
    link = (np.abs(ev) > 1e-9) & (ev.real > -30)  # not the cart's integrator, not its friction mode
    i = np.flatnonzero(link)[np.argmin(np.abs(ev[link]))]
    return float(ctr[i])


def test_near_the_tips_critical_stiffness_its_mode_is_barely_controllable():
    """k1 ≈ m_t g / L (0.58 N/m) is where the tip's upright rest loses its stiffness: just above it the slowest link
    mode is a fraction of the controllability it has at the nominal k1 (docs/controllers/adaptive.md)."""
    assert abs(PLANT.m_t * PLANT.g / PLANT.L - 0.5825) < 1e-3
    assert _tip_mode_controllability(0.59) < 0.3 * _tip_mode_controllability(2.0)


def test_adaptive_tight_holds_the_near_critical_tips_the_reward_weights_let_fall():
    """Four of seed 1000's five falls with k1 in 0.59-0.61 N/m (docs/experiments/adaptive_tight.log): the shipped design
    (the reward's weights) lets each tip drift over; conf/controller/adaptive_tight.yaml's weights hold every one."""
    from fipwc_cli.paths import controller_preset

    sc = scenario(10.0)
    runs = np.array([348, 382, 632, 1860])
    p = sc.uncertainty.apply(sc.plant, draw_runs(1000, runs, 1)[0])
    assert np.all((p.k1 > 0.59) & (p.k1 < 0.61))
    shipped = rollout(build_adaptive({"name": "adaptive"}, sc), sc, 1000, runs)
    tight = rollout(build_adaptive({"name": "adaptive", **controller_preset("adaptive_tight")}, sc), sc, 1000, runs)
    assert np.all(shipped.reward < -50) and np.all(shipped.max_abs_theta_deg > 180)
    assert np.all(tight.reward > -5) and np.all(tight.max_abs_theta_deg < 30)  # held: −0.6 to −2.4 each


def test_feedforward_of_the_inferred_disturbances_pays():
    """With d_ż the cart is kicked by the OU sample every step; feeding the inferred samples forward (the
    augmented design) makes the cost lower than the same controller designed on x alone in most runs."""
    sc = scenario(3.0, "paper")
    runs = np.arange(20)
    ff = rollout(build_adaptive({"name": "adaptive", "drift_handover": None}, sc), sc, 1000, runs).reward
    no = rollout(build_adaptive({"name": "adaptive", "drift_handover": None, "feedforward": False}, sc), sc, 1000,
                 runs).reward
    assert np.median(ff) > 0.8 * np.median(no)
    assert (ff > no).mean() > 0.7


def test_handover_gives_the_nonlinear_force_at_large_angles_and_before_the_first_design():
    sc = scenario()
    ctrl = build_adaptive({"name": "adaptive", "handover_angle": 0.4}, sc)
    law = NonlinearLaw([shipped_nonlinear_params()[k] for k in NAMES])
    x = np.array([[0.1, 0.2, 0.5, 1.0, 0.1, -0.3], [0.0, 0.1, 0.01, 0.2, -0.45, 0.0]])
    ctrl.reset(2)
    np.testing.assert_array_equal(ctrl(x), law(x))  # step 0: before the first design
    ctrl.designed[:] = True
    np.testing.assert_array_equal(ctrl(x), law(x))  # beyond 0.4 rad
    small = x * 0.1
    assert not np.array_equal(ctrl(small), law(small))


def test_drift_handover_latches_to_the_nonlinear_law():
    """With d_ż and a tiny drift threshold every run is handed over at once: the nonlinear law's results."""
    sc = scenario(1.0, "paper")
    runs = np.arange(5)
    ad = rollout(build_adaptive({"name": "adaptive", "drift_handover": 1e-9}, sc), sc, 3, runs)
    nl = rollout(NonlinearLaw([shipped_nonlinear_params()[k] for k in NAMES]), sc, 3, runs)
    np.testing.assert_array_equal(ad.reward, nl.reward)


# ------------------------------------------------------------------ per-run state and batch independence
def test_no_fused_kernel_and_state_reset_per_run():
    sc = scenario(1.0, "paper")
    ctrl = build_adaptive({"name": "adaptive", "drift_handover": None}, sc)
    assert ctrl.kernel_gains is None
    runs = np.arange(6)
    a = rollout(ctrl, sc, 5, runs)
    est_a = ctrl.estimates()
    b = rollout(ctrl, sc, 5, runs)
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(a.max_abs_phi_deg, b.max_abs_phi_deg)
    for nm in UNCERTAIN:
        np.testing.assert_array_equal(est_a[nm][0], ctrl.estimates()[nm][0])


@pytest.mark.parametrize("name", ["no_zdot", "paper"])
def test_bit_identical_across_chunk_sizes(name):
    sc = scenario(1.0, name)
    conf = {"name": "adaptive", "drift_handover": 0.05}
    runs = np.arange(10)
    whole = rollout(build_adaptive(conf, sc), sc, 7, runs)
    for size in (3, 1):
        ctrl = build_adaptive(conf, sc)
        parts = [rollout(ctrl, sc, 7, runs[i:i + size]) for i in range(0, 10, size)]
        for field in ("reward", "max_abs_phi_deg", "max_abs_theta_deg", "max_abs_z", "rms_force", "saturated_frac"):
            np.testing.assert_array_equal(np.concatenate([getattr(p, field) for p in parts]), getattr(whole, field),
                                          err_msg=f"{field}, chunks of {size}")


@pytest.mark.slow  # compiling numba's parallel kernel takes 40-90 s, more than the default run can spend on it
def test_thread_pool_kernel_gives_the_serial_bits(monkeypatch):
    """The parallel kernel (chosen by threads.use_thread_pool for large chunks) gives the serial one's bits:
    forced on a small chunk, every result and the filter's final state are identical."""
    import fipwc_cli.controllers.adaptive as adaptive

    sc = scenario(0.3, "paper")
    runs = np.arange(9)
    out = {}
    for pool in (False, True):
        monkeypatch.setattr(adaptive, "use_thread_pool", lambda n, per_step=False, pool=pool: pool)
        ctrl = build_adaptive({"name": "adaptive", "schedule": [5, 10, 20]}, sc)
        res = rollout(ctrl, sc, 3, runs)
        out[pool] = (res.reward, res.rms_force, ctrl.eta.copy(), ctrl.P.copy(), ctrl.K.copy(), ctrl.yhat.copy())
    for a, b in zip(out[False], out[True], strict=True):
        np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ config
def test_yaml_values_are_the_schema_defaults_and_build():
    """conf/controller/adaptive.yaml and AdaptiveConf are the two copies of the defaults (the builder takes the
    dataclass's for missing keys): the same keys, and every yaml value but name/label equals the field default."""
    conf = yaml.safe_load((REPO / "conf" / "controller" / "adaptive.yaml").read_text())
    conf.pop("defaults", None)  # the registry schema entry of the config group
    defaults = dataclasses.asdict(AdaptiveConf())
    assert set(conf) == set(defaults)
    for key in set(conf) - {"name", "label"}:
        assert conf[key] == defaults[key], f"conf/controller/adaptive.yaml {key}: {conf[key]!r} != {defaults[key]!r}"
    ctrl = build_adaptive(conf, scenario())
    assert isinstance(ctrl, AdaptiveController) and ctrl.name == "adaptive"
    assert build_adaptive({"name": "adaptive", "label": "ad2"}, scenario()).name == "ad2"


@pytest.mark.parametrize(("change", "match"), [
    ({"schedule": [20, 10, 40]}, r"strictly increasing.*\[20, 10, 40\]"),
    ({"schedule": [5, 5]}, r"strictly increasing.*\[5, 5\]"),
    ({"schedule": [0, 5]}, r"≥ 1.*\[0, 5\]"),
    ({"schedule": []}, r"non-empty"),
    ({"handover_angle": 0.0}, r"handover_angle must be positive, got 0\.0; e\.g\."),
    ({"handover_angle": -0.5}, r"handover_angle.*-0\.5"),
    ({"prior_spread": 0.0}, r"prior_spread must be positive.*0\.0"),
    ({"prior_spread": -0.2}, r"prior_spread.*-0\.2"),
    ({"gain": 3}, r"unknown key\(s\) \['gain'\]"),
    ({"meas_std": [1e-9] * 5}, r"meas_std must be 6 positive"),
    ({"before_design": "lqr"}, r"before_design.*'lqr'"),
    ({"drift_handover": -1.0}, r"drift_handover must be positive.*-1\.0"),
    ({"R": 0}, r"controller.R must be positive, got 0; e\.g\."),
    ({"Q": [1, 2]}, r"controller.Q must be 6"),
    ({"iterations": 0}, r"iterations must be an integer ≥ 1.*got 0; e\.g\."),
    ({"handover_params": {"sin_phi": 1.0}}, r"handover_params must give exactly"),
])
def test_bad_config_raises_one_line_naming_the_value(change, match):
    with pytest.raises(ControllerError, match=match) as e:
        build_adaptive({"name": "adaptive", **change}, scenario())
    assert "\n" not in str(e.value)


def test_prior_without_spread_fails_and_names_the_fix():
    sc = dataclasses.replace(scenario(), uncertainty=Uncertainty(enabled=False))
    with pytest.raises(ControllerError, match=r"prior spread of k1 is 0.*controller.prior_spread"):
        build_adaptive({"name": "adaptive"}, sc)
    ctrl = build_adaptive({"name": "adaptive", "prior_spread": 0.2}, sc)
    assert math.isclose(ctrl.sd[0], folded_normal_moments(2.0, 0.4)[1])
