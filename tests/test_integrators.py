"""Tests for fipwc_cli.model.integrators: RK4's order, energy conservation and dissipation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fipwc_cli.model.dynamics import energy, xdot
from fipwc_cli.model.integrators import rk4_integrate, rk4_step
from fipwc_cli.model.params import PlantParams

# A strongly nonlinear start: angles of ~20°, rates of rad/s, a held force.
X0 = np.array([0.1, -0.2, 0.3, 0.5, -0.4, 1.0])
UNDAMPED = PlantParams(b1=0.0, b2=0.0, b3=0.0)


def test_rk4_local_error_is_fifth_order():
    """One step's error ∝ dt⁵ (measured orders 4.97, 4.98 for dt = 0.004 → 0.002 → 0.001)."""
    p, F = PlantParams(), 0.5
    errs = []
    for dt in (0.004, 0.002, 0.001):
        sol = solve_ivp(lambda _t, x: xdot(x, F, p), (0.0, dt), X0, method="DOP853",
                        rtol=1e-13, atol=1e-15)
        errs.append(np.max(np.abs(rk4_step(X0, F, p, dt) - sol.y[:, -1])))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 4.7) & (orders < 5.3)), f"observed local orders {orders}"


def test_rk4_shapes_and_batch():
    rng = np.random.default_rng(0)
    X = rng.normal(0, 0.3, (8, 6))
    F = rng.normal(0, 2, 8)
    p = PlantParams()
    out = rk4_step(X, F, p, 0.01)
    assert out.shape == (8, 6)
    for i in range(8):
        np.testing.assert_allclose(out[i], rk4_step(X[i], F[i], p, 0.01), rtol=1e-13, atol=1e-15)
    assert rk4_step(X[0], F[0], p, 0.01).shape == (6,)


def rk4_reference(x, F, p, dt):
    """The textbook RK4 step, written on the vectorised numpy vector field."""
    k1 = xdot(x, F, p)
    k2 = xdot(x + 0.5 * dt * k1, F, p)
    k3 = xdot(x + 0.5 * dt * k2, F, p)
    k4 = xdot(x + dt * k3, F, p)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("tip", [False, True])
def test_rk4_step_equals_textbook_rk4_on_xdot(tip):
    """rk4_step (whatever engine runs it) is RK4 on the same vector field as xdot, batched params too."""
    rng = np.random.default_rng(3)
    n = 32
    X = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 1, n), rng.uniform(-3, 3, n),
                         rng.normal(0, 3, n), rng.uniform(-3, 3, n), rng.normal(0, 3, n)])
    F = rng.normal(0, 5, n)
    p = PlantParams(k1=rng.uniform(0, 4, n), k2=rng.uniform(0, 16, n), b1=rng.uniform(0, 0.01, n),
                    b2=rng.uniform(0, 0.01, n), b3=rng.uniform(0, 20, n), tip_phi_gravity=tip)
    for dt in (0.01, 0.001):
        ref = rk4_reference(X, F, p, dt)
        np.testing.assert_allclose(rk4_step(X, F, p, dt), ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    # scalar params and scalar force too
    ref = rk4_reference(X, 1.5, PlantParams(), 0.01)
    np.testing.assert_allclose(rk4_step(X, 1.5, PlantParams(), 0.01), ref, rtol=1e-12, atol=1e-12)


def test_rk4_step_does_not_modify_input():
    x = X0.copy()
    rk4_step(x, 1.0, PlantParams(), 0.01)
    np.testing.assert_array_equal(x, X0)


def test_rk4_integrate_equals_repeated_steps():
    p = PlantParams()
    x = X0.copy()
    for _ in range(7):
        x = rk4_step(x, 0.5, p, 0.01)
    np.testing.assert_array_equal(rk4_integrate(X0, 0.5, p, 0.01, 7), x)


def test_rk4_is_fourth_order():
    """Global error ∝ dt⁴ against a tight DOP853 reference, on a nonlinear trajectory with F held.

    Measured orders for dt = 0.0025 → 0.00125 → 0.000625: 3.91, 3.96 (coarser steps are not yet
    asymptotic because of the stiff cart mode at −66 s⁻¹).
    """
    p, F, T = PlantParams(), 0.5, 0.5
    sol = solve_ivp(lambda _t, x: xdot(x, F, p), (0.0, T), X0, method="DOP853", rtol=1e-13, atol=1e-13)
    assert sol.success
    ref = sol.y[:, -1]
    assert np.max(np.abs(ref - X0)) > 0.1  # the trajectory really goes somewhere
    steps = [200, 400, 800]
    errs = np.array([np.max(np.abs(rk4_integrate(X0, F, p, T / n, n) - ref)) for n in steps])
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 3.7) & (orders < 4.3)), f"observed orders {orders}"
    assert errs[-1] > 1e-11  # still well above the reference's own error


def test_energy_conserved_without_damping_or_force():
    """b1 = b2 = b3 = 0, F = 0: relative drift of E over 1000 steps at dt = 0.001 (measured 1.6e-9)."""
    x = X0.copy()
    e0 = energy(x, UNDAMPED)[0]
    es = np.empty(1000)
    for k in range(1000):
        x = rk4_step(x, 0.0, UNDAMPED, 0.001)
        es[k] = energy(x, UNDAMPED)[0]
    assert abs(e0) > 1e-3
    assert np.max(np.abs(es - e0)) / abs(e0) < 1e-8
    assert np.max(np.abs(x - X0)) > 0.1  # the state moved a lot while E stayed put


@pytest.mark.parametrize("tip", [False, True])
def test_energy_conserved_on_a_batch(tip):
    """Many random starts and random undamped plants at once, dt = 0.001, 300 steps.

    Some starts whip the tip round at ~10 rad/s, so the bound is looser than for X0 (measured worst
    relative drift 1.6e-8).
    """
    rng = np.random.default_rng(1)
    n = 64
    X = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 0.5, n), rng.uniform(-0.6, 0.6, n),
                         rng.normal(0, 1, n), rng.uniform(-0.6, 0.6, n), rng.normal(0, 1, n)])
    p = PlantParams(k1=rng.uniform(0.5, 4, n), k2=rng.uniform(2, 16, n), b1=np.zeros(n),
                    b2=np.zeros(n), b3=np.zeros(n), tip_phi_gravity=tip)
    e0 = energy(X, p)
    x = X
    drift = np.zeros(n)
    for _ in range(300):
        x = rk4_step(x, 0.0, p, 0.001)
        drift = np.maximum(drift, np.abs(energy(x, p) - e0))
    assert np.all(drift <= 1e-7 * np.abs(e0))


def test_energy_not_conserved_with_force():
    """The conservation test above is not vacuous: a held force pumps energy in."""
    x = rk4_integrate(np.zeros(6), 1.0, UNDAMPED, 0.001, 200)
    assert energy(x, UNDAMPED)[0] > 1e-3


@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_energy_never_increases_with_damping(dt):
    """Nominal damping, F = 0: dE/dt = −2R ≤ 0, and the RK4 steps keep it (measured: strictly falling).

    dt = 0.01 covers 10 s, dt = 0.001 covers 1 s.
    """
    p = PlantParams()
    x = X0.copy()
    es = [energy(x, p)[0]]
    for _ in range(1000):
        x = rk4_step(x, 0.0, p, dt)
        es.append(energy(x, p)[0])
    es = np.array(es)
    assert np.all(np.diff(es) <= 1e-12 * es[0])
    assert es[-1] < 0.8 * es[0]  # and it really dissipates (measured 0.64 at dt=0.001, 0.03 at 0.01)


def test_energy_never_increases_with_random_damping():
    rng = np.random.default_rng(2)
    n = 64
    X = rng.normal(0, 0.3, (n, 6))
    p = PlantParams(b1=rng.uniform(0, 0.01, n), b2=rng.uniform(0, 0.01, n), b3=rng.uniform(0, 20, n))
    e = energy(X, p)
    x = X
    for _ in range(300):
        x = rk4_step(x, 0.0, p, 0.002)
        e_new = energy(x, p)
        assert np.all(e_new <= e + 1e-12 * np.abs(e))
        e = e_new
