"""Tests for fipwc_cli.model.dynamics, pinned to the independent sympy derivation."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from fipwc_cli.model.derivation import derive
from fipwc_cli.model.dynamics import (
    RATE_INDICES,
    energy,
    generalized_forces,
    mass_matrix,
    solve3_sym,
    xdot,
)
from fipwc_cli.model.params import UNCERTAIN, PlantParams

N_STATES = 50
RTOL = 1e-10


def random_plant(rng: np.random.Generator, tip_phi_gravity: bool) -> PlantParams:
    """Every constant drawn (not only the uncertain ones), so a swapped symbol cannot hide."""
    nominal = PlantParams()
    vals = {n: getattr(nominal, n) * rng.uniform(0.3, 3.0)
            for n in ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g")}
    return PlantParams(**vals, tip_phi_gravity=tip_phi_gravity)


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    x = np.empty((n, 6))
    x[:, 0] = rng.normal(0, 2, n)  # z [m]
    x[:, [1, 3, 5]] = rng.normal(0, 3, (n, 3))  # rates
    x[:, [2, 4]] = rng.uniform(-np.pi, np.pi, (n, 2))  # angles
    return x


def param_vector(p: PlantParams) -> tuple[float, ...]:
    return tuple(float(getattr(p, n)) for n in ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g"))


@pytest.fixture(scope="module", params=[False, True], ids=["paper", "tip_phi_gravity"])
def case(request):
    """(derivation, lambdified (M, Q, E), plant, states, forces) for one gravity option."""
    tip = request.param
    d = derive(tip)
    rng = np.random.default_rng(1234 + tip)
    plants = [random_plant(rng, tip) for _ in range(3)] + [PlantParams(tip_phi_gravity=tip)]
    return d, d.numeric(), plants, random_states(rng, N_STATES), rng.normal(0, 5, N_STATES)


def assert_close_rows(actual: np.ndarray, expected: np.ndarray, rtol: float = RTOL) -> None:
    """Per-row check, relative to the row's largest magnitude (entries can be exactly 0)."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    a = actual.reshape(len(actual), -1)
    e = expected.reshape(len(expected), -1)
    scale = np.maximum(np.max(np.abs(e), axis=1, keepdims=True), 1e-300)
    err = np.max(np.abs(a - e) / scale)
    assert err < rtol, f"max relative error {err:.3g} >= {rtol:g}"


def reference(case, p):
    _, (Mf, Qf, Ef), _, X, Fs = case
    pv = param_vector(p)
    M = np.array([np.array(Mf(x, pv), dtype=float) for x in X])
    Q = np.array([np.array(Qf(x, f, pv), dtype=float).reshape(3) for x, f in zip(X, Fs, strict=True)])
    E = np.array([float(Ef(x, pv)) for x in X])
    qdd = np.linalg.solve(M, Q[..., None])[..., 0]
    xd = np.empty_like(X)
    xd[:, [0, 2, 4]] = X[:, [1, 3, 5]]
    xd[:, [1, 3, 5]] = qdd
    return M, Q, E, xd


# ---------------------------------------------------------------- vs the symbolic reference

def test_mass_matrix_matches_sympy(case):
    for p in case[2]:
        M, _, _, _ = reference(case, p)
        assert_close_rows(mass_matrix(case[3], p), M)


def test_mass_matrix_symmetric_positive_definite(case):
    for p in case[2]:
        m = mass_matrix(case[3], p)
        np.testing.assert_array_equal(m, np.swapaxes(m, 1, 2))
        assert np.all(np.linalg.eigvalsh(m) > 0)


def test_generalized_forces_match_sympy(case):
    for p in case[2]:
        _, Q, _, _ = reference(case, p)
        assert_close_rows(generalized_forces(case[3], case[4], p), Q)


def test_xdot_matches_sympy(case):
    for p in case[2]:
        _, _, _, xd = reference(case, p)
        assert_close_rows(xdot(case[3], case[4], p), xd)


def test_energy_matches_sympy(case):
    for p in case[2]:
        _, _, E, _ = reference(case, p)
        np.testing.assert_allclose(energy(case[3], p), E, rtol=RTOL, atol=RTOL * np.max(np.abs(E)))


def test_energy_is_zero_at_upright_rest(case):
    for p in case[2]:
        assert energy(np.zeros(6), p)[0] == 0.0


def test_power_balance(case):
    """dE/dt = F ż − 2R along the numeric vector field (R: the derivation's Rayleigh function).

    Ties xdot to the Lagrangian's energy and the dissipation function, independently of how the
    Euler-Lagrange equations were assembled.
    """
    d, _, plants, X, Fs = case
    gradE = sp.lambdify([d.state, d.params], [sp.diff(d.energy, s) for s in d.state], "numpy")
    R = sp.lambdify([d.state, d.params], d.rayleigh, "numpy")
    for p in plants:
        pv = param_vector(p)
        xd = xdot(X, Fs, p)
        dE = np.array([np.dot(np.array(gradE(x, pv), dtype=float), f) for x, f in zip(X, xd, strict=True)])
        expected = np.array([f * x[1] - 2 * float(R(x, pv)) for x, f in zip(X, Fs, strict=True)])
        scale = np.abs(expected) + np.abs([f * x[1] for x, f in zip(X, Fs, strict=True)]) + 1e-12
        assert np.max(np.abs(dE - expected) / scale) < 1e-9


def test_rayleigh_is_nonnegative(case):
    d, _, plants, X, _ = case
    R = sp.lambdify([d.state, d.params], d.rayleigh, "numpy")
    for p in plants:
        assert all(float(R(x, param_vector(p))) >= 0 for x in X)


# ---------------------------------------------------------------- shapes and batching

def test_single_state_shape():
    p = PlantParams()
    x = np.array([0.1, 0.2, 0.3, -0.4, 0.5, -0.6])
    out = xdot(x, 1.0, p)
    assert out.shape == (6,)
    np.testing.assert_array_equal(out, xdot(x[None], 1.0, p)[0])
    np.testing.assert_array_equal(out[[0, 2, 4]], x[[1, 3, 5]])


def test_batched_params_equal_per_row_single_calls():
    rng = np.random.default_rng(7)
    n = 40
    X = random_states(rng, n)
    F = rng.normal(0, 5, n)
    vals = {name: getattr(PlantParams(), name) * rng.uniform(0.2, 2.0, n) for name in UNCERTAIN}
    p = PlantParams(**vals)
    batched = xdot(X, F, p)
    assert batched.shape == (n, 6)
    for i in range(n):
        single = xdot(X[i], F[i], p.run(i))
        np.testing.assert_allclose(batched[i], single, rtol=1e-13, atol=1e-13 * np.max(np.abs(single)))
    e = energy(X, p)
    for i in range(n):
        assert e[i] == pytest.approx(energy(X[i], p.run(i))[0], rel=1e-13, abs=1e-15)


def test_scalar_force_broadcasts():
    rng = np.random.default_rng(8)
    X = random_states(rng, 5)
    p = PlantParams()
    np.testing.assert_array_equal(xdot(X, 2.5, p), xdot(X, np.full(5, 2.5), p))


def test_xdot_does_not_modify_input():
    x = np.array([[0.1, 0.2, 0.3, -0.4, 0.5, -0.6]])
    x0 = x.copy()
    xdot(x, 1.0, PlantParams())
    np.testing.assert_array_equal(x, x0)


def test_solve3_sym_equals_linalg_solve():
    rng = np.random.default_rng(9)
    a = rng.normal(size=(200, 3, 3))
    m = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(3)  # symmetric positive definite
    b = rng.normal(size=(200, 3))
    np.testing.assert_allclose(solve3_sym(m, b), np.linalg.solve(m, b[..., None])[..., 0],
                               rtol=1e-9, atol=1e-11)
    # and on the plant's own mass matrices
    X = random_states(rng, 200)
    mm = mass_matrix(X, PlantParams())
    np.testing.assert_allclose(solve3_sym(mm, b), np.linalg.solve(mm, b[..., None])[..., 0],
                               rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------- physics facts

def dthdd_dF(x: np.ndarray, p: PlantParams) -> np.ndarray:
    """∂(z̈, φ̈, θ̈)/∂F; exact by one difference because ẋ is affine in F."""
    return (xdot(x, 1.0, p) - xdot(x, 0.0, p))[..., list(RATE_INDICES)]


@pytest.mark.parametrize("tip", [False, True])
def test_force_has_no_direct_effect_on_theta_at_upright(tip):
    """docs/architecture.md: the force has no direct effect on θ̈ at x = 0. Holds to round-off."""
    rng = np.random.default_rng(10)
    for p in [PlantParams(tip_phi_gravity=tip)] + [random_plant(rng, tip) for _ in range(5)]:
        d = dthdd_dF(np.zeros(6), p)
        assert abs(d[0]) > 1.0 and abs(d[1]) > 1.0  # F does move the cart and the beam at once
        assert abs(d[2]) < 1e-12 * abs(d[0])  # measured ~2e-15 relative: round-off only


def test_force_effect_on_theta_vanishes_exactly_when_beam_is_straight():
    """Symbolically, (M⁻¹)[θ, z] ∝ cos φ cos(θ−φ) − cos θ: zero at x = 0 and whenever θ = φ, not otherwise."""
    d = derive(False)
    phi, th = d.state[2], d.state[4]
    cof = sp.simplify(d.M.adjugate()[2, 0])
    assert sp.simplify(cof.subs({phi: 0, th: 0})) == 0
    assert sp.simplify(cof.subs(th, phi)) == 0
    # numerically: clearly non-zero once the pendulum bends
    p = PlantParams()
    d_bent = dthdd_dF(np.array([0.0, 0.0, 0.3, 0.0, -0.2, 0.0]), p)
    assert abs(d_bent[2]) > 1e-2 * abs(d_bent[0])
    d_straight = dthdd_dF(np.array([0.4, 1.0, 0.25, -2.0, 0.25, 3.0]), p)
    assert abs(d_straight[2]) < 1e-12 * abs(d_straight[0])


@pytest.mark.parametrize("tip", [False, True])
def test_mirror_symmetry(tip):
    """(x, F) -> (−x, −F) gives −ẋ: the plant has no preferred side."""
    rng = np.random.default_rng(11)
    X = random_states(rng, N_STATES)
    F = rng.normal(0, 5, N_STATES)
    for p in [PlantParams(tip_phi_gravity=tip), random_plant(rng, tip)]:
        a, b = xdot(X, F, p), xdot(-X, -F, p)
        np.testing.assert_allclose(b, -a, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))
        np.testing.assert_allclose(energy(-X, p), energy(X, p), rtol=1e-12)


def test_upright_is_an_equilibrium():
    for tip in (False, True):
        np.testing.assert_array_equal(xdot(np.zeros(6), 0.0, PlantParams(tip_phi_gravity=tip)), np.zeros(6))


def test_cart_position_does_not_enter_the_dynamics():
    rng = np.random.default_rng(12)
    X = random_states(rng, 10)
    Y = X.copy()
    Y[:, 0] += 123.0
    p = PlantParams()
    np.testing.assert_array_equal(xdot(X, 1.0, p), xdot(Y, 1.0, p))


def test_tip_phi_gravity_changes_only_the_phi_potential():
    x = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    p0, p1 = PlantParams(), PlantParams(tip_phi_gravity=True)
    dq = generalized_forces(x, 0.0, p1) - generalized_forces(x, 0.0, p0)
    np.testing.assert_allclose(dq[0], [0.0, p0.m_t * p0.g * p0.l * np.sin(0.3), 0.0], atol=1e-15)
    dE = energy(x, p1) - energy(x, p0)
    assert dE[0] == pytest.approx(-p0.m_t * p0.g * p0.l * (1 - np.cos(0.3)), rel=1e-12)
