"""Tests for fipwc_cli.disturbances: OU processes, per-run random streams, parametric uncertainty."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from fipwc_cli.disturbances import OUChannel, OUDisturbance, Uncertainty, draw_runs, run_rng
from fipwc_cli.model.params import UNCERTAIN, PlantParams

N_PATHS = 100_000


def simulate(dist: OUDisturbance, steps: int, dt: float, seed: int = 0, n: int = N_PATHS,
             keep: tuple[int, ...] = ()) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Run n parallel paths for ``steps`` updates; returns (final y (n, 3), {k: y after update k})."""
    rng = np.random.default_rng(seed)
    y = dist.initial(n)
    kept = {}
    for k in range(1, steps + 1):
        y = dist.step(y, rng.standard_normal((n, 3)), dt)
        if k in keep:
            kept[k] = y
    return y, kept


def three(kappa, sigma, mu=0.0, y0=0.0, **kw) -> OUDisturbance:
    """Three channels with per-channel kappa/sigma lists and a common μ, y0."""
    ch = [OUChannel(kappa=k, sigma=s, mu=mu, y0=y0) for k, s in zip(kappa, sigma, strict=True)]
    return OUDisturbance(zdot=ch[0], phidot=ch[1], thetadot=ch[2], **kw)


# ---------------------------------------------------------------- defaults

def test_paper_defaults():
    d = OUDisturbance()
    assert [c.kappa for c in d.channels] == [0.01, 10.0, 10.0]
    assert [c.mu for c in d.channels] == [0.0, 0.0, 0.0]
    assert [c.y0 for c in d.channels] == [0.0, 0.0, 0.0]
    np.testing.assert_allclose([c.sigma for c in d.channels], [0.1, np.pi / 180, np.pi / 180], rtol=1e-15)
    assert d.sigma_is == "diffusion" and d.discretization == "exact"


def test_exact_coefficients():
    d = three([0.01, 10.0, 3.0], [0.1, 0.02, 0.5])
    dt = 0.01
    a, c, s, on = d.coefficients(dt)
    kap, sig = np.array([0.01, 10.0, 3.0]), np.array([0.1, 0.02, 0.5])
    np.testing.assert_allclose(a, np.exp(-kap * dt), rtol=1e-15)
    np.testing.assert_allclose(s, sig * np.sqrt((1 - np.exp(-2 * kap * dt)) / (2 * kap)), rtol=1e-12)
    np.testing.assert_array_equal(c, 0.0)
    np.testing.assert_array_equal(on, 1.0)


def test_euler_coefficients():
    d = three([0.01, 10.0, 3.0], [0.1, 0.02, 0.5], discretization="euler")
    a, _, s, _ = d.coefficients(0.01)
    np.testing.assert_allclose(a, [1 - 1e-4, 0.9, 0.97], rtol=1e-15)
    np.testing.assert_allclose(s, np.array([0.1, 0.02, 0.5]) * 0.1, rtol=1e-15)


# ---------------------------------------------------------------- OU statistics (many parallel paths)

@pytest.mark.parametrize("discretization", ["exact", "euler"])
def test_mean_reversion_from_y0(discretization):
    """E[y_n | y_0] = μ + (y_0 − μ) e^{−κ n dt} (exact), (1 − κ dt)^n for Euler."""
    kappa, dt = np.array([0.5, 10.0, 3.0]), 0.01
    mu, y0 = 0.2, 1.5
    d = three(kappa, [0.3, 0.3, 0.3], mu=mu, y0=y0, discretization=discretization)
    _, ys = simulate(d, 20, dt, n=40_000, keep=(1, 5, 20))
    decay = np.exp(-kappa * dt) if discretization == "exact" else 1 - kappa * dt
    for n, y in ys.items():
        expected = mu + (y0 - mu) * decay**n
        se = y.std(axis=0) / np.sqrt(len(y))
        assert np.all(np.abs(y.mean(axis=0) - expected) < 5 * se), n
    # the two discretisations are told apart: κ dt = 0.1 → e^{-2} vs 0.9^20 on the φ̇ channel
    assert abs(np.exp(-10.0 * 0.2) - 0.9**20) > 20 * ys[20][:, 1].std() / np.sqrt(40_000)


def test_conditional_mean_reversion_regression():
    """Slope of E[y_{k+n} | y_k] on y_k is e^{−κ n dt} (Markov: holds from any y_k distribution)."""
    kappa, dt, k, n = np.array([2.0, 10.0, 25.0]), 0.01, 20, 8
    d = three(kappa, [0.5, 0.5, 0.5])
    _, ys = simulate(d, k + n, dt, seed=1, keep=(k, k + n))
    for j in range(3):
        slope = np.polyfit(ys[k][:, j], ys[k + n][:, j], 1)[0]
        assert slope == pytest.approx(np.exp(-kappa[j] * n * dt), abs=0.01)


@pytest.mark.parametrize("sigma_is", ["diffusion", "stationary_std"])
def test_stationary_variance_convention(sigma_is):
    """Stationary variance σ²/(2κ) for "diffusion", σ² for "stationary_std".

    κ ∈ {2, 10, 40} makes the two conventions differ by a factor 2κ ∈ {4, 20, 80}; the estimate's
    relative error is ~√(2/N) ≈ 0.45%, so either mix-up fails by far. The exact discretisation is
    exact for any dt, so dt = 0.05 reaches stationarity (κt ≥ 4) in 40 steps.
    """
    kappa, sigma, dt = np.array([2.0, 10.0, 40.0]), np.array([0.1, 0.5, 0.02]), 0.05
    d = three(kappa, sigma, sigma_is=sigma_is)
    y, _ = simulate(d, 40, dt, seed=2)
    theory = sigma**2 / (2 * kappa) if sigma_is == "diffusion" else sigma**2
    np.testing.assert_allclose(y.var(axis=0), theory, rtol=0.03)
    np.testing.assert_allclose(d.stationary_std(), np.sqrt(theory), rtol=1e-14)
    assert np.all(np.abs(y.mean(axis=0)) < 5 * np.sqrt(theory / N_PATHS))


def test_finite_time_variance_of_slow_channel():
    """The paper's ż channel (κ = 0.01) is far from stationary within an episode:
    Var y(t) = σ²(1 − e^{−2κt})/(2κ) ≈ σ² t, with the default diffusion convention."""
    d = OUDisturbance()
    dt, steps = 0.01, 50
    y, _ = simulate(d, steps, dt, seed=3)
    t = steps * dt
    kap = np.array([0.01, 10.0, 10.0])
    sig = np.array([0.1, np.radians(1.0), np.radians(1.0)])
    theory = sig**2 * (1 - np.exp(-2 * kap * t)) / (2 * kap)
    np.testing.assert_allclose(y.var(axis=0), theory, rtol=0.03)
    # a stationary_std reading of σ = 0.1 would give 2κ = 1/50 of this variance on ż
    assert theory[0] == pytest.approx(0.1**2 * t, rel=0.03)


def test_euler_maruyama_close_to_theory_for_small_kappa_dt():
    """Euler-Maruyama's stationary variance is σ²/(2κ) / (1 − κ dt/2): ≤ 1% high at κ dt ≤ 0.02."""
    kappa, sigma, dt = np.array([2.0, 4.0, 3.0]), np.array([0.3, 0.3, 0.3]), 0.005
    d = three(kappa, sigma, discretization="euler")
    y, _ = simulate(d, 400, dt, seed=4, n=20_000)  # κ·t ≥ 4
    np.testing.assert_allclose(y.var(axis=0), sigma**2 / (2 * kappa), rtol=0.05)
    # the discrete recursion's own fixed point, exactly: s² / (1 − a²)
    a, _, s, _ = d.coefficients(dt)
    np.testing.assert_allclose(s**2 / (1 - a**2), sigma**2 / (2 * kappa) / (1 - kappa * dt / 2), rtol=1e-12)


def test_euler_and_exact_agree_as_dt_shrinks():
    kappa, sigma = np.array([0.01, 10.0, 10.0]), np.array([0.1, 0.02, 0.02])
    d_ex = three(kappa, sigma)
    d_eu = three(kappa, sigma, discretization="euler")
    for dt, tol in ((0.01, 0.06), (0.001, 0.006)):
        a1, _, s1, _ = d_ex.coefficients(dt)
        a2, _, s2, _ = d_eu.coefficients(dt)
        np.testing.assert_allclose(a2, a1, rtol=tol)
        np.testing.assert_allclose(s2, s1, rtol=tol)


def test_paths_equals_repeated_step():
    d = OUDisturbance()
    rng = np.random.default_rng(5)
    xi = rng.standard_normal((4, 30, 3))
    p = d.paths(xi, 0.01)
    y = d.initial(4)
    for k in range(30):
        y = d.step(y, xi[:, k], 0.01)
        np.testing.assert_array_equal(p[:, k], y)
    # the first sample is already one update away from y0 = 0
    np.testing.assert_allclose(p[:, 0], xi[:, 0] * d.coefficients(0.01)[2], rtol=1e-15)


@pytest.mark.parametrize("which", [0, 1, 2])
def test_disabled_channel_gives_zeros(which):
    chans = [OUChannel(kappa=1.0, sigma=0.5, mu=0.3, y0=2.0) for _ in range(3)]
    chans[which] = OUChannel(kappa=1.0, sigma=0.5, mu=0.3, y0=2.0, enabled=False)
    d = OUDisturbance(zdot=chans[0], phidot=chans[1], thetadot=chans[2])
    xi = np.random.default_rng(6).standard_normal((5, 50, 3))
    p = d.paths(xi, 0.01)
    np.testing.assert_array_equal(p[..., which], 0.0)
    np.testing.assert_array_equal(d.initial(5)[:, which], 0.0)
    others = [j for j in range(3) if j != which]
    assert np.all(np.abs(p[..., others]) > 0)


def test_no_zdot_scenario_keeps_other_channels_identical():
    """Switching ż off leaves the φ̇, θ̇ samples untouched (draws are still consumed)."""
    on = OUDisturbance()
    off = OUDisturbance(zdot=OUChannel(kappa=0.01, sigma=0.1, enabled=False))
    _, xi = draw_runs(0, [7], 100)
    a, b = on.paths(xi, 0.01), off.paths(xi, 0.01)
    np.testing.assert_array_equal(b[..., 0], 0.0)
    np.testing.assert_array_equal(a[..., 1:], b[..., 1:])


@pytest.mark.parametrize(("field", "value"), [("kappa", 0.0), ("kappa", -1.0), ("sigma", -0.1),
                                              ("kappa", math.nan), ("sigma", math.inf), ("mu", math.nan),
                                              ("y0", math.inf)])
def test_bad_channel_values_raise(field, value):
    kw = {"kappa": 1.0, "sigma": 0.1, field: value}
    with pytest.raises(ValueError, match=field):
        OUChannel(**kw)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="sigma_is"):
        OUDisturbance(sigma_is="std")
    with pytest.raises(ValueError, match="discretization"):
        OUDisturbance(discretization="milstein")
    with pytest.raises(ValueError, match="spread"):
        Uncertainty(spread="covariance")
    with pytest.raises(ValueError, match="scale"):
        Uncertainty(scale=-0.5)
    with pytest.raises(ValueError, match="scale"):
        Uncertainty(scale=math.nan)


# ---------------------------------------------------------------- per-run streams

def test_run_is_independent_of_its_batch():
    pa, oa = draw_runs(42, [3, 4, 5], 50)
    pb, ob = draw_runs(42, [4], 50)
    np.testing.assert_array_equal(pa[1], pb[0])
    np.testing.assert_array_equal(oa[1], ob[0])
    pc, oc = draw_runs(42, np.array([9, 4]), 50)
    np.testing.assert_array_equal(pc[1], pb[0])
    np.testing.assert_array_equal(oc[1], ob[0])


def test_streams_differ_between_runs_and_seeds():
    p, o = draw_runs(42, [0, 1], 20)
    assert not np.allclose(p[0], p[1]) and not np.allclose(o[0], o[1])
    p2, o2 = draw_runs(43, [0], 20)
    assert not np.allclose(p2[0], p[0]) and not np.allclose(o2[0], o[0])
    # (seed, run) is not confused with (run, seed)
    a, _ = draw_runs(1, [2], 1)
    b, _ = draw_runs(2, [1], 1)
    assert not np.allclose(a, b)


def test_draw_runs_shapes_and_longer_episode_extends_shorter():
    p, o = draw_runs(0, [0, 1, 2], 30)
    assert p.shape == (3, len(UNCERTAIN)) and o.shape == (3, 30, 3)
    p_long, o_long = draw_runs(0, [0, 1, 2], 60)
    np.testing.assert_array_equal(p_long, p)
    np.testing.assert_array_equal(o_long[:, :30], o)


def test_one_by_one_draws_equal_block_draws():
    """The env draws 5 normals at reset and then 3 per step; the MC engine draws one block."""
    pxi, oxi = draw_runs(11, [5], 100)
    g = run_rng(11, 5)
    np.testing.assert_array_equal(g.standard_normal(len(UNCERTAIN)), pxi[0])
    for k in range(100):
        np.testing.assert_array_equal(g.standard_normal((1, 3))[0], oxi[0, k])
    # and scalar draws one at a time
    g = run_rng(11, 5)
    flat = np.array([g.standard_normal() for _ in range(5 + 300)])
    np.testing.assert_array_equal(flat[:5], pxi[0])
    np.testing.assert_array_equal(flat[5:].reshape(100, 3), oxi[0])


def test_run_rng_is_reproducible_and_validates():
    np.testing.assert_array_equal(run_rng(3, 8).standard_normal(10), run_rng(3, 8).standard_normal(10))
    with pytest.raises(ValueError, match="non-negative"):
        run_rng(-1, 0)
    with pytest.raises(ValueError, match="non-negative"):
        run_rng(0, -1)


# ---------------------------------------------------------------- parametric uncertainty

def foldnorm_moments(mu: float, s: float) -> tuple[float, float]:
    """Mean and variance of |N(μ, s²)| from the closed form."""
    mean = s * np.sqrt(2 / np.pi) * np.exp(-(mu**2) / (2 * s**2)) + mu * (1 - 2 * stats.norm.cdf(-mu / s))
    return mean, mu**2 + s**2 - mean**2


@pytest.mark.parametrize("spread", ["std", "variance"])
def test_folded_normal_moments(spread):
    n = 200_000
    u = Uncertainty(spread=spread)
    nominal = PlantParams()
    xi = np.random.default_rng(12).standard_normal((n, 5))
    p = u.apply(nominal, xi)
    assert p.batch_size == n
    for name in UNCERTAIN:
        v = np.asarray(getattr(p, name))
        nom = nominal.nominal_of(name)
        s = 0.5 * nom if spread == "std" else np.sqrt(0.5 * nom)
        mean, var = foldnorm_moments(nom, s)
        # cross-check the formula against scipy's folded normal
        fm, fv = stats.foldnorm.stats(nom / s, scale=s, moments="mv")
        assert mean == pytest.approx(float(fm), rel=1e-10)
        assert var == pytest.approx(float(fv), rel=1e-10)
        assert np.all(v >= 0)
        assert abs(v.mean() - mean) < 5 * np.sqrt(var / n), name
        assert v.var() == pytest.approx(var, rel=0.03), name
        assert stats.kstest(v, stats.foldnorm(nom / s, scale=s).cdf).pvalue > 1e-4, name


def test_variance_spread_folds_small_nominals_hard():
    """With s² = 0.5·nominal, b1 = 0.001 has s ≈ 0.022: the draw is essentially half-normal (mean ≈ 18×b1)."""
    xi = np.random.default_rng(13).standard_normal((100_000, 5))
    b1 = np.asarray(Uncertainty(spread="variance").apply(PlantParams(), xi).b1)
    assert b1.mean() == pytest.approx(np.sqrt(0.5 * 0.001) * np.sqrt(2 / np.pi), rel=0.02)
    assert b1.mean() > 10 * 0.001


def test_uncertainty_is_the_formula_draw_by_draw():
    xi = np.random.default_rng(14).standard_normal((10, 5))
    nominal = PlantParams()
    p = Uncertainty().apply(nominal, xi)
    for j, name in enumerate(UNCERTAIN):
        nom = nominal.nominal_of(name)
        np.testing.assert_allclose(getattr(p, name), np.abs(nom + 0.5 * nom * xi[:, j]), rtol=1e-15)
    # the masses and geometry are never drawn
    assert (p.m_t, p.m_b, p.m_c, p.L, p.g) == (nominal.m_t, nominal.m_b, nominal.m_c, nominal.L, nominal.g)


def test_single_draw_gives_scalar_plant():
    xi = np.random.default_rng(15).standard_normal(5)
    p = Uncertainty().apply(PlantParams(), xi)
    assert p.batch_size is None
    assert all(isinstance(getattr(p, n), float) for n in UNCERTAIN)
    batched = Uncertainty().apply(PlantParams(), xi[None])
    assert all(getattr(p, n) == getattr(batched.run(0), n) for n in UNCERTAIN)


def test_disabled_uncertainty_gives_nominal():
    nominal = PlantParams()
    xi = np.random.default_rng(16).standard_normal((8, 5))
    u = Uncertainty(enabled=False)
    p = u.apply(nominal, xi)
    assert p.batch_size == 8
    for name in UNCERTAIN:
        np.testing.assert_array_equal(getattr(p, name), nominal.nominal_of(name))
    single = u.apply(nominal, xi[0])
    assert all(getattr(single, n) == getattr(nominal, n) for n in UNCERTAIN)
    # scale 0 is the nominal plant too
    p0 = Uncertainty(scale=0.0).apply(nominal, xi)
    for name in UNCERTAIN:
        np.testing.assert_array_equal(getattr(p0, name), nominal.nominal_of(name))


def test_validation_edges_found_by_mutation_testing():
    """Survivors of a cosmic-ray run, killed: σ = 0 is a valid (silent) channel, a negative seed or run is
    refused on its own, and the uncertainty spec is immutable like the other specs."""
    import dataclasses

    from fipwc_cli.disturbances import OUChannel, Uncertainty, run_rng

    assert OUChannel(kappa=1.0, sigma=0.0).sigma == 0.0
    with pytest.raises(ValueError, match="sigma must be non-negative"):
        OUChannel(kappa=1.0, sigma=-1e-12)
    for seed, run in ((-1, 0), (0, -1)):
        with pytest.raises(ValueError, match="non-negative"):
            run_rng(seed, run)
    with pytest.raises(dataclasses.FrozenInstanceError):
        Uncertainty().scale = 1.0


def test_draw_runs_are_numpys_own_streams():
    """draw_runs fills in numba; the numbers are numpy's own per-run streams, bit for bit."""
    runs = np.arange(5, 300)
    pxi, oxi = draw_runs(4, runs, 50)
    for j in (0, 1, 100, len(runs) - 1):
        g = run_rng(4, int(runs[j]))
        np.testing.assert_array_equal(pxi[j], g.standard_normal(5))
        np.testing.assert_array_equal(oxi[j], g.standard_normal((50, 3)))
