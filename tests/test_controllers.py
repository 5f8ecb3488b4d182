import math

import control
import numpy as np
import pytest

from fipwc_cli.controllers.linear import PDGains, lqr_gain, pd, zero
from fipwc_cli.controllers.registry import CONTROLLERS, build
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.linearize import linearize
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.transition import RewardSpec
from tests.helpers import PredictorAdapter

P, S, R = PlantParams(), SimParams(), RewardSpec()


def _sc(plant, sim, reward):
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.sim.scenario import Scenario

    return Scenario(plant, OUDisturbance(), Uncertainty(), sim, reward)


def test_pd_pushes_towards_the_lean():
    c = pd(PDGains(kp_phi=3.0, kd_phi=0.5, kp_theta=2.0, kd_theta=0.25, kp_z=-1.0, kd_z=-0.5))
    x = np.array([[0.0, 0.0, 0.1, 0.0, 0.0, 0.0],   # midpoint leans +z
                  [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],   # tip rotating towards +z
                  [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])  # cart displaced +z
    F = c(x)
    assert F[0] == pytest.approx(0.3)
    assert F[1] == pytest.approx(0.25)
    assert F[2] == pytest.approx(-1.0)


def test_zero_controller_is_zero():
    assert np.all(zero()(np.random.default_rng(0).normal(size=(7, 6))) == 0.0)


def test_lqr_matches_python_control_dlqr_on_zoh_model():
    Q = np.diag(R.weights)
    K, Sric, E = lqr_gain(P, S.dt, Q, R.force_weight)
    A, B = linearize(P)
    sysd = control.c2d(control.ss(A, B, np.eye(6), np.zeros((6, 1))), S.dt, "zoh")
    K2, _, _ = control.dlqr(sysd.A, sysd.B, Q, R.force_weight)
    np.testing.assert_allclose(K, np.asarray(K2).ravel(), rtol=1e-10)
    # closed loop (A_d - B_d K) is stable: all poles strictly inside the unit circle
    poles = np.linalg.eigvals(sysd.A - sysd.B @ K[None, :])
    assert np.max(np.abs(poles)) < 1.0
    np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.abs(E)), rtol=1e-8)
    # and the Riccati solution is symmetric positive semi-definite
    np.testing.assert_allclose(Sric, Sric.T, atol=1e-9 * np.abs(Sric).max())
    assert np.min(np.linalg.eigvalsh(Sric)) > -1e-9


def test_lqr_built_from_config_uses_reward_weights_by_default():
    c = build({"name": "lqr", "Q": None, "R": None, "discrete": True, "design": "nominal"}, _sc(P, S, R))
    K, _, _ = lqr_gain(P, S.dt, np.diag(R.weights), R.force_weight)
    np.testing.assert_allclose(c.K, K)
    x = np.random.default_rng(1).normal(size=(5, 6))
    np.testing.assert_allclose(c(x), -x @ K)


def _one_step(u, F_max):
    """The engine's saturation: one kernel step of five runs at rest, requested forces ``u``."""
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.kernel import Chunk
    from fipwc_cli.sim.scenario import Scenario

    sc = Scenario(P, OUDisturbance(), Uncertainty(), SimParams(F_max=F_max), R)
    ch = Chunk(sc, P, np.zeros((len(u), 1, 3)))
    ch.advance(np.asarray(u, dtype=float), 0)
    return ch.F, ch.nsat.astype(bool)


def test_saturation_counts_hits():
    F, sat = _one_step([-30.0, -20.0, 0.0, 19.9, 25.0], 20.0)
    np.testing.assert_array_equal(F, [-20.0, -20.0, 0.0, 19.9, 20.0])
    np.testing.assert_array_equal(sat, [True, True, False, False, True])


def test_no_limit_applies_the_request_bit_for_bit():
    u = np.array([-1e11, -20.0, 0.0, 3.5, 7e10])
    F, sat = _one_step(u, None)
    assert F.tobytes() == u.tobytes() and not sat.any()


def test_predictor_adapter_normalises_and_clips():
    c = pd(PDGains(kp_phi=100.0))
    ad = PredictorAdapter(c, 20.0)
    obs = np.array([[0, 0, 0.1, 0, 0, 0], [0, 0, 1.0, 0, 0, 0]], dtype=np.float32)
    a, state = ad.predict(obs, deterministic=True)
    assert state is None and a.shape == (2, 1) and a.dtype == np.float32
    np.testing.assert_allclose(a[:, 0], [0.5, 1.0], rtol=1e-6)
    a1, _ = ad.predict(obs[0])
    assert a1.shape == (1,)


@pytest.mark.parametrize("conf, fragment", [
    ({"name": "bogus"}, "unknown controller 'bogus'"),
    ({"name": "pd", "gainz": {}}, "unknown key(s) ['gainz']"),
    ({"name": "pd", "gains": {"kp_psi": 1.0}}, "unknown PD gain(s) ['kp_psi']"),
    ({"name": "pd", "gains": {"kp_phi": math.nan}}, "kp_phi must be a finite number"),
    ({"name": "pd", "gains": {"kd_theta": math.inf}}, "kd_theta must be a finite number"),
    ({"name": "lqr", "R": -1.0}, "controller.R must be a positive number"),
    ({"name": "lqr", "Q": [1, 2, 3]}, "controller.Q must be 6 non-negative finite numbers"),
])
def test_bad_controller_configs_fail_with_a_named_value(conf, fragment):
    with pytest.raises(ControllerError) as e:
        build(conf, _sc(P, S, R))
    assert fragment in str(e.value)
    assert "\n" not in str(e.value)


def test_every_shipped_controller_kind_is_known():
    assert {"zero", "pd", "lqr", "nonlinear", "policy"} <= set(CONTROLLERS)
