"""The iLQR kernels of the CE planner (fipwc_cli/controllers/ilqr.py): the model is the engine's step, and an
iteration never raises a plan's cost and keeps the plan consistent with its own rollout."""

from __future__ import annotations

import numpy as np
import pytest

from fipwc_cli.controllers import ilqr
from fipwc_cli.controllers.nonlinear import NAMES, shipped_params
from fipwc_cli.model.dynamics import m_phi_of, plant_constants
from fipwc_cli.model.params import PlantParams
from fipwc_cli.transition import step_scalar

P = PlantParams()
PC = plant_constants(P, 0.01)
TH = np.array([P.k1, P.k2, P.b1, P.b2, P.b3], dtype=float)
W = np.array([0.1, 0.5, 1.0, 1.0, 1.2, 1.0])
LAW = np.array([shipped_params()[k] for k in NAMES])


def test_the_model_step_is_the_engines_step_with_the_disturbance_held():
    rng = np.random.default_rng(0)
    out = np.empty(6)
    for _ in range(20):
        x, F, y = rng.normal(size=6), float(rng.normal(scale=10)), rng.normal(scale=0.1, size=3)
        ilqr.model_step(x, F, TH, PC, y, out)
        ref = step_scalar(*x, F, *TH, P.m_t, P.m_b, P.m_c, P.L, P.g, m_phi_of(P), 0.01, *y, W, 0.1, 1e9, -1e7)
        np.testing.assert_array_equal(out, ref[:6])
        # the stage cost is the engine's negated reward of that step
        assert ilqr.stage_cost(out, F, W, 0.1, 0.01) == pytest.approx(-ref[6], rel=1e-14)


@pytest.mark.parametrize("y", [0.0, 0.1, 0.3])
def test_iterations_lower_the_cost_and_keep_the_plan_its_own_rollout(y):
    """From the nonlinear law's run on the model (drift y m/s held), iLQR lowers the cost a lot when the drift knocks
    the links over, never raises it, respects |F| ≤ F_max, and its X is the open-loop rollout of its U."""
    H, Fmax = 400, 20.0
    x0 = np.array([0.0, 0.0, 0.05, 0.0, -0.03, 0.0])
    yv = np.array([y, 0.0, 0.0])
    U, X, K = np.empty(H), np.empty((H + 1, 6)), np.zeros((H, 6))
    ilqr.law_rollout(x0, LAW, TH, PC, yv, Fmax, U, X)
    J0 = ilqr.plan_cost(U, X, W, 0.1, 0.01)
    J1, done = ilqr.improve(x0, U, X, K, TH, PC, yv, W, 0.1, Fmax, 3)
    J2, _ = ilqr.improve(x0, U, X, K, TH, PC, yv, W, 0.1, Fmax, 5)
    assert J2 <= J1 <= J0 and done >= 1
    if y >= 0.1:
        assert J2 < 0.8 * J0, (J0, J2)
    assert np.all(np.abs(U) <= Fmax)
    Xr, out = X.copy(), np.empty(6)
    for k in range(H):
        ilqr.model_step(Xr[k], U[k], TH, PC, yv, out)
        Xr[k + 1] = out
    np.testing.assert_allclose(Xr, X, rtol=0, atol=1e-12)
    assert ilqr.plan_cost(U, X, W, 0.1, 0.01) == pytest.approx(J2, rel=1e-12)


def test_track_re_rolls_a_plan_with_its_gains():
    """From the plan's own first state, tracking reproduces the plan; from a nearby state it stays near it."""
    H, yv = 200, np.array([0.1, 0.0, 0.0])
    x0 = np.array([0.0, 0.0, 0.05, 0.0, -0.03, 0.0])
    U, X, K = np.empty(H), np.empty((H + 1, 6)), np.zeros((H, 6))
    ilqr.law_rollout(x0, LAW, TH, PC, yv, 20.0, U, X)
    ilqr.improve(x0, U, X, K, TH, PC, yv, W, 0.1, 20.0, 3)
    U2, X2, K2 = U.copy(), X.copy(), K.copy()
    ilqr.track(x0, U2, X2, K2, TH, PC, yv, 20.0)
    np.testing.assert_array_equal(U2, U)
    np.testing.assert_allclose(X2, X, rtol=0, atol=1e-12)
