"""Tests for fipwc_cli.model.linearize: Jacobians, eigenvalues, open-loop stability."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.stats import norm

from fipwc_cli.disturbances import Uncertainty, draw_runs
from fipwc_cli.model.derivation import derive
from fipwc_cli.model.dynamics import mass_matrix, xdot
from fipwc_cli.model.linearize import linear_matrices, linearize, open_loop_stable
from fipwc_cli.model.params import PlantParams


def fd_jacobians(p: PlantParams, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of xdot at x = 0, F = 0."""
    A = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        A[:, j] = (xdot(e, 0.0, p) - xdot(-e, 0.0, p)) / (2 * h)
    B = ((xdot(np.zeros(6), h, p) - xdot(np.zeros(6), -h, p)) / (2 * h))[:, None]
    return A, B


def plants():
    rng = np.random.default_rng(3)
    out = [PlantParams(), PlantParams(tip_phi_gravity=True), PlantParams(k1=0.1, k2=0.3)]
    for tip in (False, True):
        for _ in range(3):
            nominal = PlantParams()
            vals = {n: getattr(nominal, n) * rng.uniform(0.3, 3.0)
                    for n in ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g")}
            out.append(PlantParams(**vals, tip_phi_gravity=tip))
    return out


@pytest.mark.parametrize("p", plants())
def test_A_and_B_equal_finite_differences(p):
    A, B = linearize(p)
    Afd, Bfd = fd_jacobians(p)
    assert A.shape == (6, 6) and B.shape == (6, 1)
    np.testing.assert_allclose(A, Afd, rtol=1e-6, atol=1e-7 * np.max(np.abs(A)))
    np.testing.assert_allclose(B, Bfd, rtol=1e-6, atol=1e-7 * np.max(np.abs(B)))


def test_B_has_no_direct_path_to_theta():
    """docs/architecture.md: F has no direct effect on θ̈ at x = 0 (B[θ̇] is round-off, ~1e-14)."""
    _, B = linearize(PlantParams())
    assert abs(B[5, 0]) < 1e-12 * abs(B[1, 0])
    assert B[1, 0] == pytest.approx(1 / 0.18, rel=1e-12)  # at x = 0 the cart alone takes F: 1/m_c
    assert B[3, 0] < -1.0  # the beam is kicked backwards


def test_linear_matrices_are_the_model_at_zero():
    p = PlantParams()
    M0, D, K = linear_matrices(p)
    np.testing.assert_allclose(M0, mass_matrix(np.zeros(6), p)[0], rtol=1e-15)
    np.testing.assert_allclose(K, np.diag([0.0, 8 * 0.16**2 - 0.0215 * 9.81 * 0.16,
                                           2 * 0.32**2 - 0.019 * 9.81 * 0.32]), rtol=1e-14)
    # docs/architecture.md's spring/gravity numbers
    assert p.k1 * p.L**2 == pytest.approx(0.2048)
    assert p.m_t * p.g * p.L == pytest.approx(0.0596, abs=1e-4)
    assert p.k2 * p.l**2 == pytest.approx(0.2048)
    assert p.m_b * p.g * p.l == pytest.approx(0.0337, abs=1e-4)
    # D is the Hessian of the (symbolic) Rayleigh function at rest
    d = derive(False)
    rates = [d.state[i] for i in (1, 3, 5)]
    H = sp.hessian(d.rayleigh, rates).subs({s: 0 for s in d.state})
    pv = dict(zip(d.params, (p.m_t, p.m_b, p.m_c, p.L, p.k1, p.k2, p.b1, p.b2, p.b3, p.g), strict=True))
    np.testing.assert_allclose(D, np.array(H.subs(pv), dtype=float), rtol=1e-13)
    assert np.all(np.linalg.eigvalsh(D) >= -1e-15)


def test_nominal_eigenvalues_match_design():
    """docs/architecture.md: about −66.14, −0.2185 ± 19.86j, −0.0933 ± 7.697j and 0."""
    ev = np.linalg.eigvals(linearize(PlantParams())[0])
    expected = np.array([-66.14, -0.2185 + 19.86j, -0.2185 - 19.86j, -0.0933 + 7.697j, -0.0933 - 7.697j, 0])
    for e in expected:
        nearest = ev[np.argmin(np.abs(ev - e))]
        assert abs(nearest.real - e.real) <= max(5e-4 * abs(e.real), 1e-9), (e, nearest)
        assert abs(nearest.imag - e.imag) <= 5e-4 * abs(e.imag) + 1e-9, (e, nearest)
    assert np.sum(np.abs(ev) < 1e-9) == 1  # the cart position's pure integrator


def test_nominal_plant_is_open_loop_stable_and_lightly_damped():
    p = PlantParams()
    stable = open_loop_stable(p)
    assert stable.shape == () and bool(stable)
    ev = np.linalg.eigvals(linearize(p)[0])
    osc = ev[np.abs(ev.imag) > 1]
    damping_ratio = -osc.real / np.abs(osc)
    assert np.all((damping_ratio > 0) & (damping_ratio < 0.02))


def test_weak_springs_are_open_loop_unstable():
    p = PlantParams(k1=0.1)
    assert not bool(open_loop_stable(p))
    assert np.max(np.linalg.eigvals(linearize(p)[0]).real) > 1.0
    assert not bool(open_loop_stable(PlantParams(k2=0.5)))


def test_tip_phi_gravity_can_destabilise():
    # k2 between m_b g / l (1.32) and (m_b + m_t) g / l (2.48)
    p = PlantParams(k2=1.9)
    assert bool(open_loop_stable(p))
    assert not bool(open_loop_stable(p.replace(tip_phi_gravity=True)))


def test_open_loop_stable_batched():
    p = PlantParams(k1=np.array([2.0, 0.1, 2.0, 3.0]), k2=np.array([8.0, 8.0, 0.5, 4.0]),
                    b3=np.array([12.0, 12.0, 12.0, 0.5]))
    out = open_loop_stable(p)
    assert out.shape == (4,)
    np.testing.assert_array_equal(out, [True, False, False, True])
    for i in range(4):
        assert out[i] == bool(open_loop_stable(p.run(i)))


def test_linearize_batched_equals_per_run():
    rng = np.random.default_rng(4)
    n = 6
    p = PlantParams(k1=rng.uniform(0.2, 4, n), k2=rng.uniform(0.5, 16, n), b1=rng.uniform(0, 0.01, n),
                    b2=rng.uniform(0, 0.01, n), b3=rng.uniform(0, 20, n))
    A, B = linearize(p)
    assert A.shape == (n, 6, 6)
    for i in range(n):
        Ai, Bi = linearize(p.run(i))
        np.testing.assert_allclose(A[i], Ai, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(B, Bi)
        np.testing.assert_allclose(A[i], fd_jacobians(p.run(i))[0], rtol=1e-6,
                                   atol=1e-7 * np.max(np.abs(Ai)))


def test_share_of_unstable_draws():
    """docs/architecture.md: about 11% of parameter draws are open-loop unstable.

    The upright is unstable iff k1 < m_t g / L or k2 < m_b g / l (damping is positive), so with
    kᵢ ~ |N(kᵢ, (kᵢ/2)²)| the share is 1 − (1 − P1)(1 − P2) = 10.81%. Measured on 4000 draws of
    seeds 0-4: 10.2-11.5%.
    """
    p0 = PlantParams()
    pxi, _ = draw_runs(2024, np.arange(4000), 0)
    p = Uncertainty().apply(p0, pxi)
    stable = open_loop_stable(p)
    share = 1.0 - stable.mean()

    def p_below(nom, thresh):  # P(|N(nom, (nom/2)²)| < thresh)
        s = 0.5 * nom
        return norm.cdf((thresh - nom) / s) - norm.cdf((-thresh - nom) / s)

    exact = 1 - (1 - p_below(p0.k1, p0.m_t * p0.g / p0.L)) * (1 - p_below(p0.k2, p0.m_b * p0.g / p0.l))
    assert exact == pytest.approx(0.1081, abs=5e-4)
    assert 0.08 < share < 0.14
    sigma = np.sqrt(exact * (1 - exact) / len(stable))
    assert abs(share - exact) < 4 * sigma
    # the eigenvalue test and the static spring test agree draw by draw
    np.testing.assert_array_equal(stable, p.open_loop_stable_springs())
