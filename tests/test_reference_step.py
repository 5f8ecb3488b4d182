"""An independent reference for one environment step, and for a whole study built from the documented rules.

The documented step rule (docs/architecture.md, ``fipwc_cli/transition.py``'s docstring), re-implemented here in plain
numpy from the symbolic Euler-Lagrange derivation, with nothing taken from the engine:

1. ``x⁻ = RK4(x_k, F_k, dt)``, the force held over the step (a textbook RK4 on ``M(q) q̈ = Q``, solved
   with ``numpy.linalg.solve``);
2. ``x_{k+1} = x⁻ + y_k`` on ż, φ̇, θ̇ (indices 1, 3, 5);
3. ``r_k = −dt (Σᵢ wᵢ x_{k+1,i}² + 0.1 F_k²)``, w = [0.1, 0.5, 1, 1, 1.2, 1] (the paper's eq. 12);
4. any ``|x_{k+1,i}| > 1e9`` or non-finite: ``r_k = −1e7`` and the run has diverged.

The reference (everything above the ``# ---- tests`` line) uses neither ``fipwc_cli.transition`` nor
``fipwc_cli.model.integrators`` nor ``fipwc_cli.model.dynamics``: its EOM come from
:mod:`fipwc_cli.model.derivation` (sympy, lambdified), its numbers from :mod:`fipwc_cli.model.params`
and the paper. The engine's :func:`~fipwc_cli.transition.transition` is the thing under test. Agreement
is at round-off level (the two differ only in the order of floating-point operations: the engine solves
the 3×3 system by its adjugate and computes cos(θ−φ) by the angle-difference identity). A convergence
check against ``scipy.integrate.solve_ivp`` at tight tolerance pins the RK4 itself: fourth order, same ODE.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from fipwc_cli import builders as B
from fipwc_cli.controllers.base import Controller
from fipwc_cli.kernel import transition
from fipwc_cli.model.derivation import derive
from fipwc_cli.model.params import PlantParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec  # under test only: the reference above never calls it
from fipwc_cli.validate import compose

# The paper's numbers, written down here rather than read from the engine.
PAPER_W = np.array([0.1, 0.5, 1.0, 1.0, 1.2, 1.0])  # on [z, ż, φ, φ̇, θ, θ̇]²
PAPER_FORCE_W = 0.1
PAPER_BOUND = 1e9
PAPER_DIVERGED_R = -1e7
DT = 0.01  # s
RATES = (1, 3, 5)  # ż, φ̇, θ̇
UNC = ("k1", "k2", "b1", "b2", "b3")
SYMS = ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g")  # derivation's parameter order

# Round-off tolerances, relative to 1 + |x| (measured: ~1e-15 for one step, ~1e-13 after 100).
TOL_ONE = 1e-14
TOL_100 = 1e-11


@lru_cache(maxsize=2)
def _eom(tip_phi_gravity: bool):
    """Lambdified entries of ``M(q)`` and ``Q(q, q̇, F)`` from the sympy derivation, one function each."""
    d = derive(tip_phi_gravity)
    args = [*d.state, d.force, *d.params]
    M = [[sp.lambdify(args, d.M[i, j], "numpy") for j in range(3)] for i in range(3)]
    Q = [sp.lambdify(args, d.Q[i], "numpy") for i in range(3)]
    return M, Q


def ref_params(p: PlantParams, n: int) -> list[np.ndarray]:
    """The ten plant constants in the derivation's order, each broadcast to (n,)."""
    return [np.broadcast_to(np.asarray(getattr(p, s), dtype=float), (n,)) for s in SYMS]


def ref_xdot(x: np.ndarray, F: np.ndarray, P: list[np.ndarray], tip: bool) -> np.ndarray:
    """ẋ = [ż, z̈, φ̇, φ̈, θ̇, θ̈] with q̈ = M⁻¹ Q, for states (n, 6)."""
    M, Q = _eom(tip)
    n = len(x)
    args = [*x.T, F, *P]
    m = np.empty((n, 3, 3))
    q = np.empty((n, 3))
    for i in range(3):
        q[:, i] = Q[i](*args)
        for j in range(3):
            m[:, i, j] = M[i][j](*args)
    acc = np.linalg.solve(m, q[..., None])[..., 0]
    return np.column_stack([x[:, 1], acc[:, 0], x[:, 3], acc[:, 1], x[:, 5], acc[:, 2]])


def ref_rk4(x, F, P, dt, tip=False):
    """Classic RK4, F held over the step."""
    k1 = ref_xdot(x, F, P, tip)
    k2 = ref_xdot(x + 0.5 * dt * k1, F, P, tip)
    k3 = ref_xdot(x + 0.5 * dt * k2, F, P, tip)
    k4 = ref_xdot(x + dt * k3, F, P, tip)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def ref_step(x, F, p: PlantParams, y, dt=DT, w=PAPER_W, fw=PAPER_FORCE_W, bound=PAPER_BOUND,
             div_r=PAPER_DIVERGED_R, disturb_after=True):
    """The documented rule: RK4, then the OU sample on the rates, then the reward, then the divergence rule.

    ``disturb_after=False`` is the wrong order (sample added before the RK4 step), kept only to show that
    the tests can tell the two apart.
    """
    n = len(x)
    F = np.broadcast_to(np.asarray(F, dtype=float), (n,))
    y = np.broadcast_to(np.asarray(y, dtype=float), (n, 3))
    P = ref_params(p, n)
    with np.errstate(all="ignore"):
        if disturb_after:
            xn = ref_rk4(x, F, P, dt, p.tip_phi_gravity)
            xn[:, RATES] += y
        else:
            x0 = x.copy()
            x0[:, RATES] += y
            xn = ref_rk4(x0, F, P, dt, p.tip_phi_gravity)
        div = ~np.all(np.abs(xn) <= bound, axis=1)  # NaN compares False: diverged
        r = np.where(div, div_r, -dt * (np.sum(np.asarray(w) * xn * xn, axis=1) + fw * F * F))
    return xn, r, div


def ref_ou_coefficients(dt):
    """Exact discretisation of dy = −κ y dt + σ dW (σ the diffusion coefficient) with the paper's κ, σ."""
    kappa = np.array([0.01, 10.0, 10.0])  # 1/s
    sigma = np.array([0.1, math.pi / 180, math.pi / 180])  # m/s, 1 deg/s, 1 deg/s
    a = np.exp(-kappa * dt)
    return a, sigma * np.sqrt((1 - np.exp(-2 * kappa * dt)) / (2 * kappa))


def random_plants(rng, n, tip=False) -> PlantParams:
    """Nominal masses and length; k1, k2, b1, b2, b3 drawn per run as |N(nominal, (0.5·nominal)²)|."""
    nom = PlantParams(tip_phi_gravity=tip)
    return nom.replace(**{k: np.abs(getattr(nom, k) * (1 + 0.5 * rng.standard_normal(n))) for k in UNC})


def random_states(rng, n):
    x = np.empty((n, 6))
    x[:, 0] = rng.normal(0, 1, n)  # z [m]
    x[:, RATES] = rng.normal(0, 3, (n, 3))  # rates [m/s, rad/s]
    x[:, [2, 4]] = rng.uniform(-np.pi, np.pi, (n, 2))  # angles [rad]
    return x


def random_samples(rng, n):
    """Disturbance samples much larger than the paper's, so a misplaced one cannot hide in round-off."""
    return rng.normal(0, 1, (n, 3)) * np.array([0.3, 0.5, 0.5])


# ---- tests: the engine against the reference ---------------------------------------------------------------


def assert_states_close(actual, expected, tol):
    err = np.abs(actual - expected) / (1 + np.abs(expected))
    assert np.all(err <= tol), f"max scaled error {err.max():.3g} > {tol:g}"


@pytest.mark.parametrize("tip", [False, True], ids=["paper", "tip_phi_gravity"])
def test_one_step_equals_reference(tip):
    rng = np.random.default_rng(13 + tip)
    n = 256
    x, p, y = random_states(rng, n), random_plants(rng, n, tip), random_samples(rng, n)
    F = rng.normal(0, 10, n)
    xn, r, div = transition(x, F, p, y, DT, RewardSpec())
    xr, rr, dr = ref_step(x, F, p, y)
    assert_states_close(xn, xr, TOL_ONE)
    np.testing.assert_allclose(r, rr, rtol=1e-13, atol=0)
    assert not div.any() and not dr.any()
    # The order matters far beyond the tolerance: adding the sample before RK4 would be caught.
    xw, rw, _ = ref_step(x, F, p, y, disturb_after=False)
    assert np.max(np.abs(xw - xr) / (1 + np.abs(xr))) > 1e6 * TOL_ONE
    assert np.max(np.abs(rw - rr) / np.abs(rr)) > 1e6 * 1e-13


def test_one_step_with_other_reward_weights_uses_each_weight_on_its_own_state():
    rng = np.random.default_rng(7)
    n = 64
    x, p, y = random_states(rng, n), random_plants(rng, n), random_samples(rng, n)
    F = rng.normal(0, 10, n)
    w = tuple(rng.uniform(0.1, 3.0, 6))  # all different: a swapped index cannot cancel
    spec = RewardSpec(weights=w, force_weight=0.37, bound=50.0, diverged_reward=-123.0)
    _, r, div = transition(x, F, p, y, DT, spec)
    _, rr, dr = ref_step(x, F, p, y, w=np.array(w), fw=0.37, bound=50.0, div_r=-123.0)
    np.testing.assert_array_equal(div, dr)
    np.testing.assert_allclose(r, rr, rtol=1e-13, atol=0)


def test_one_hundred_steps_equal_reference():
    """100 steps (1 s) from near upright, random forces held per step and the paper's OU samples
    (independent exact discretisation here), on 128 random plants."""
    rng = np.random.default_rng(100)
    n = 128
    p = random_plants(rng, n)
    x = np.zeros((n, 6))
    x[:, [2, 4]] = rng.normal(0, 0.05, (n, 2))
    xr = x.copy()
    a, s = ref_ou_coefficients(DT)
    y = np.zeros((n, 3))
    total, total_r = np.zeros(n), np.zeros(n)
    worst = 0.0
    for _ in range(100):
        F = rng.normal(0, 3, n)
        y = a * y + s * rng.standard_normal((n, 3))
        x, r, div = transition(x, F, p, y, DT, RewardSpec())
        xr, rr, dr = ref_step(xr, F, p, y)
        assert not div.any() and not dr.any()
        worst = max(worst, float(np.max(np.abs(x - xr) / (1 + np.abs(xr)))))
        total += r
        total_r += rr
    assert worst <= TOL_100, worst
    np.testing.assert_allclose(total, total_r, rtol=1e-11, atol=0)
    assert np.abs(xr[:, [2, 4]]).max() > 0.5  # the runs did move far from upright: a real test of the EOM


@pytest.mark.parametrize("channel", [0, 1, 2], ids=["zdot", "phidot", "thetadot"])
def test_each_disturbance_channel_on_its_own(channel):
    """A sample only in one channel changes exactly its rate state (by exactly the sample), nothing else,
    and the reward follows the reference on the disturbed state."""
    rng = np.random.default_rng(21 + channel)
    n = 64
    x, p = random_states(rng, n), random_plants(rng, n)
    F = rng.normal(0, 10, n)
    y = np.zeros((n, 3))
    y[:, channel] = rng.normal(0, 0.5, n)
    x0, r0, _ = transition(x, F, p, np.zeros((n, 3)), DT, RewardSpec())
    x1, r1, _ = transition(x, F, p, y, DT, RewardSpec())
    idx = RATES[channel]
    others = [i for i in range(6) if i != idx]
    np.testing.assert_array_equal(x1[:, others], x0[:, others])  # bit for bit
    np.testing.assert_array_equal(x1[:, idx], x0[:, idx] + y[:, channel])  # the sample, added after the step
    xr, rr, _ = ref_step(x, F, p, y)
    assert_states_close(x1, xr, TOL_ONE)
    np.testing.assert_allclose(r1, rr, rtol=1e-13, atol=0)
    # The reward moved by exactly the weighted change of that state's square.
    dr = -DT * PAPER_W[idx] * (x1[:, idx] ** 2 - x0[:, idx] ** 2)
    np.testing.assert_allclose(r1 - r0, dr, rtol=1e-9, atol=1e-15)


def test_divergence_rule_bound_and_non_finite():
    p = PlantParams()
    n = 6
    spec = RewardSpec()
    # At rest with F = 0 the only nonzero state, z, does not move: z = 1e9 stays in, the next float leaves.
    x = np.zeros((n, 6))
    x[0, 0] = PAPER_BOUND
    x[1, 0] = np.nextafter(PAPER_BOUND, np.inf)
    x[2, 0] = -np.nextafter(PAPER_BOUND, np.inf)
    y = np.zeros((n, 3))
    y[3, 0] = 2e9  # a sample pushes ż past the bound
    y[4, 2] = np.nan  # a non-finite sample
    x[5, 1] = np.inf  # a non-finite state
    xn, r, div = transition(x, np.zeros(n), p, y, DT, spec)
    xr, rr, dr = ref_step(x, np.zeros(n), p, y)
    np.testing.assert_array_equal(div, [False, True, True, True, True, True])
    np.testing.assert_array_equal(dr, div)
    assert xn[0, 0] == xr[0, 0] == PAPER_BOUND and xn[1, 0] > PAPER_BOUND
    assert r[0] == rr[0] == -DT * PAPER_W[0] * PAPER_BOUND**2
    np.testing.assert_array_equal(r[1:], np.full(n - 1, PAPER_DIVERGED_R))


@pytest.mark.parametrize("i", range(6))
def test_divergence_rule_applies_to_every_state(i):
    x = np.zeros((1, 6))
    x[0, i] = 2e9
    _, r, div = transition(x, np.zeros(1), PlantParams(), np.zeros((1, 3)), DT, RewardSpec())
    assert div[0] and r[0] == PAPER_DIVERGED_R


def test_engine_rk4_converges_to_solve_ivp_at_fourth_order():
    """The engine's step (y = 0) against scipy's DOP853 at rtol = atol = 1e-13 over one dt = 0.01 s,
    taken in 1, 2, 4, 8 sub-steps: the error falls ~16× per halving (4th order) towards the exact flow of
    the derived ODE with the force held."""
    M, Q = _eom(False)
    rng = np.random.default_rng(5)
    nom = PlantParams()
    for _ in range(3):
        p = nom.replace(**{k: float(abs(getattr(nom, k) * (1 + 0.5 * rng.standard_normal()))) for k in UNC})
        P = [float(getattr(p, s)) for s in SYMS]
        x = random_states(rng, 1)[0]
        F = float(rng.normal(0, 10))

        def f(t, s, F=F, P=P):
            args = [*s, F, *P]
            m = np.array([[M[i][j](*args) for j in range(3)] for i in range(3)], dtype=float)
            acc = np.linalg.solve(m, np.array([Q[i](*args) for i in range(3)], dtype=float))
            return [s[1], acc[0], s[3], acc[1], s[5], acc[2]]

        exact = solve_ivp(f, (0.0, DT), x, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
        errs = []
        for sub in (1, 2, 4, 8):
            xs = x[None].copy()
            for _ in range(sub):
                xs, _, _ = transition(xs, np.array([F]), p, np.zeros((1, 3)), DT / sub, RewardSpec())
            errs.append(float(np.max(np.abs(xs[0] - exact))))
        ratios = [errs[k] / errs[k + 1] for k in range(3)]
        assert errs[-1] < 1e-5 and errs[-1] > 1e-11, errs  # converging, and still far above DOP853's error
        assert 13.0 < ratios[-1] < 20.0, ratios  # 2⁴ = 16
        assert all(r > 13.0 for r in ratios), ratios


def test_reference_rk4_agrees_with_solve_ivp():
    """Sanity of the reference itself: its RK4 over 8 sub-steps matches DOP853 to RK4's truncation error."""
    M, Q = _eom(False)
    rng = np.random.default_rng(6)
    p = random_plants(rng, 1)
    P1 = [float(np.asarray(getattr(p, s)).reshape(-1)[0]) for s in SYMS]
    x = random_states(rng, 1)
    F = np.array([3.0])

    def f(t, s):
        args = [*s, 3.0, *P1]
        m = np.array([[M[i][j](*args) for j in range(3)] for i in range(3)], dtype=float)
        acc = np.linalg.solve(m, np.array([Q[i](*args) for i in range(3)], dtype=float))
        return [s[1], acc[0], s[3], acc[1], s[5], acc[2]]

    exact = solve_ivp(f, (0.0, DT), x[0], method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    xs = x.copy()
    for _ in range(8):
        xs = ref_rk4(xs, F, ref_params(p, 1), DT / 8)
    assert np.max(np.abs(xs[0] - exact)) < 1e-5


class _Linear(Controller):
    """``F = G·x`` [N], a fixed law strong enough to reach the 20 N limit now and then."""

    name = "reference-linear"
    G = np.array([2.0, -8.0, 150.0, 2.0, 60.0, 1.0])

    def __call__(self, x):
        return x @ self.G


def test_rollout_of_the_shipped_config_equals_the_reference_study():
    """End to end: the batch engine as configured by the shipped YAML (plant, disturbance, uncertainty, sim
    = paper) equals a reference study built only from the paper and docs/architecture.md: run i draws from
    PCG64(SeedSequence([seed, i])) five normals for k1, k2, b1, b2, b3 ~ |N(nominal, (0.5·nominal)²)|, then
    three normals per step for the OU updates (exact, σ the diffusion coefficient, 1 deg/s in rad/s); the
    sample of step k is added after step k; F is clipped at ±20 N."""
    seed, runs, steps = 3, np.arange(5, 21), 100
    cfg = compose(["sim.duration=1.0"])
    sc = Scenario(plant=B.build_plant(cfg), disturbance=B.build_disturbance(cfg),
                  uncertainty=B.build_uncertainty(cfg), sim=B.build_sim(cfg), reward=B.build_reward(cfg))
    ctrl = _Linear()
    res = rollout(ctrl, sc, seed, runs)

    n = len(runs)
    pxi, oxi = np.empty((n, 5)), np.empty((n, steps, 3))
    for j, i in enumerate(runs):
        g = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, int(i)])))
        pxi[j] = g.standard_normal(5)
        oxi[j] = g.standard_normal((steps, 3))
    nominal = {"k1": 2.0, "k2": 8.0, "b1": 0.001, "b2": 0.001, "b3": 12.0}  # the paper's appendix
    drawn = {k: np.abs(v + 0.5 * v * pxi[:, j]) for j, (k, v) in enumerate(nominal.items())}
    p = PlantParams(m_t=0.019, m_b=0.0215, m_c=0.18, L=0.32, g=9.81, **drawn)
    a, s = ref_ou_coefficients(DT)
    x, y, total, saturated = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    for k in range(steps):
        u = ctrl(x)
        saturated += np.abs(u) >= 20.0
        y = a * y + s * oxi[:, k]
        x, r, div = ref_step(x, np.clip(u, -20.0, 20.0), p, y)
        assert not div.any()
        total += r
    for k in drawn:
        np.testing.assert_array_equal(res.params[k], drawn[k])
    assert saturated.any()  # the force limit was exercised
    np.testing.assert_array_equal(res.steps, np.full(n, steps))
    np.testing.assert_allclose(res.reward, total, rtol=1e-10, atol=0)


@pytest.mark.parametrize("weights", [(0.1, 0.5, 1.0, 1.0, 1.2), (0.1, 0.5, 1.0, 1.0, 1.2, 1.0, 1.0),
                                     (0.1, 0.5, 1.0, 1.0, 1.2, float("inf")), (0.1, 0.5, -0.5, 1.0, 1.2, 1.0),
                                     (0.1, 0.5, float("nan"), 1.0, 1.2, 1.0)])
def test_reward_weights_must_be_six_finite_non_negative_numbers(weights):
    """Killed mutants of RewardSpec's check (found by cosmic-ray): a count other than 6, inf, a negative or
    NaN weight is refused; zero weights are allowed."""
    with pytest.raises(ValueError, match=r"reward\.weights must be 6 non-negative numbers"):
        RewardSpec(weights=weights)
    assert RewardSpec(weights=(0.0,) * 6).weights == (0.0,) * 6
