"""Tests for fipwc_cli.model.params: the paper's constants, validation, batching."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams

# The paper's appendix, "Simulation Parameter Values" (SI units).
PAPER = {
    "m_t": 0.019, "m_b": 0.0215, "m_c": 0.18, "L": 0.32,
    "b1": 0.001, "b2": 0.001, "b3": 12.0, "k1": 2.0, "k2": 8.0, "g": 9.81,
}


# ---------------------------------------------------------------- PlantParams defaults

@pytest.mark.parametrize("name", sorted(PAPER))
def test_defaults_equal_paper_appendix(name):
    assert getattr(PlantParams(), name) == PAPER[name]


def test_defaults_are_the_paper_model_as_printed():
    p = PlantParams()
    assert p.tip_phi_gravity is False
    assert UNCERTAIN == ("k1", "k2", "b1", "b2", "b3")


def test_l_is_half_L_and_derived_not_stored():
    p = PlantParams()
    assert p.l == pytest.approx(0.16, abs=1e-15)
    assert "l" not in {f.name for f in dataclasses.fields(PlantParams)}
    # derived quantities follow the stored field, so they cannot go stale
    q = p.replace(L=0.5)
    assert q.l == 0.25
    assert q.total_mass == pytest.approx(0.18 + 0.0215 + 0.019)


def test_total_mass():
    assert PlantParams().total_mass == pytest.approx(0.2205, rel=1e-14)


def test_frozen():
    p = PlantParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.k1 = 3.0  # type: ignore[misc]


def test_replace_returns_changed_copy():
    p = PlantParams()
    q = p.replace(k1=3.0)
    assert q.k1 == 3.0 and p.k1 == 2.0
    assert q.k2 == p.k2


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("m_t", -0.01), ("m_b", -1.0), ("m_c", -0.18), ("m_c", 0.0), ("L", 0.0), ("L", -0.32),
        ("g", -9.81),
        ("m_t", math.nan), ("m_c", math.inf), ("L", math.nan), ("g", -math.inf),
        ("k1", -2.0), ("k2", -1e-9), ("b1", -0.001), ("b2", -1.0), ("b3", -12.0),
        ("k1", math.nan), ("k2", math.inf), ("b3", -math.inf), ("b1", math.nan),
    ],
)
def test_bad_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"\b{field}\b") as exc:
        PlantParams(**{field: value})
    # the message says how to fix it
    assert f"plant.{field}" in str(exc.value)


@pytest.mark.parametrize("field", UNCERTAIN)
def test_bad_entry_in_batched_array_raises(field):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        PlantParams(**{field: np.array([1.0, 2.0, -3.0])})
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        PlantParams(**{field: np.array([1.0, np.nan])})


@pytest.mark.parametrize("field", UNCERTAIN)
def test_zero_stiffness_and_damping_are_legal(field):
    assert getattr(PlantParams(**{field: 0.0}), field) == 0.0


def test_replace_validates_again():
    with pytest.raises(ValueError, match="k2"):
        PlantParams().replace(k2=-8.0)


# ---------------------------------------------------------------- SimParams

def test_sim_defaults():
    s = SimParams()
    assert s.dt == 0.01
    assert s.duration == 10.0
    assert s.steps == 1000


@pytest.mark.parametrize(("dt", "steps"), [(0.001, 10000), (0.02, 500), (0.005, 2000), (0.03, 333)])
def test_steps_is_rounded_duration_over_dt(dt, steps):
    assert SimParams(dt=dt).steps == steps


def test_steps_is_at_least_one():
    assert SimParams(dt=1.0, duration=0.1).steps == 1


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf, -math.inf])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match=r"sim\.dt"):
        SimParams(dt=dt)


@pytest.mark.parametrize("field", ["duration", "F_max"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_bad_duration_and_force_limit_raise(field, value):
    with pytest.raises(ValueError, match=rf"sim\.{field}"):
        SimParams(**{field: value})


# ---------------------------------------------------------------- batching

def test_scalar_params_have_no_batch_size():
    assert PlantParams().batch_size is None


def test_batched_params():
    k1 = np.array([1.0, 2.0, 3.0, 4.0])
    b3 = np.array([10.0, 11.0, 12.0, 13.0])
    p = PlantParams(k1=k1, b3=b3)
    assert p.batch_size == 4
    for i in range(4):
        r = p.run(i)
        assert r.batch_size is None
        assert isinstance(r.k1, float) and isinstance(r.b3, float)
        assert r.k1 == k1[i] and r.b3 == b3[i]
        # unbatched fields are carried over unchanged
        assert r.k2 == p.k2 and r.b1 == p.b1 and r.m_t == p.m_t and r.L == p.L
    assert p.run(-1).k1 == 4.0


def test_run_of_single_plant_is_the_plant():
    p = PlantParams(k1=1.5)
    r = p.run(0)
    assert all(getattr(r, n) == getattr(p, n) for n in UNCERTAIN)


def test_mismatched_batch_shapes_raise():
    p = PlantParams(k1=np.ones(3), k2=np.ones(4))
    with pytest.raises(ValueError, match="mismatched"):
        _ = p.batch_size


def test_nominal_of():
    p = PlantParams(k1=np.array([1.0, 2.0]))
    assert p.nominal_of("k2") == 8.0
    with pytest.raises(ValueError, match="k1"):
        p.nominal_of("k1")


def test_open_loop_stable_springs():
    # the threshold: k1 L² > m_t g L  <=>  k1 > m_t g / L;  k2 l² > m_b g l  <=>  k2 > m_b g / l
    p = PlantParams()
    k1c = p.m_t * p.g / p.L
    k2c = p.m_b * p.g / p.l
    k2c_tip = (p.m_b + p.m_t) * p.g / p.l
    assert bool(p.open_loop_stable_springs())
    q = PlantParams(k1=np.array([k1c * 0.99, k1c * 1.01, 2.0, 2.0, 2.0]),
                    k2=np.array([8.0, 8.0, k2c * 0.99, k2c * 1.01, (k2c + k2c_tip) / 2]))
    np.testing.assert_array_equal(q.open_loop_stable_springs(), [False, True, False, True, True])
    # with the tip's gravity on φ, the last plant's beam spring no longer wins
    q2 = q.replace(tip_phi_gravity=True)
    np.testing.assert_array_equal(q2.open_loop_stable_springs(), [False, True, False, False, False])


def test_physical_size_admits_its_edges_and_refuses_beyond_them():
    from fipwc_cli.model.params import PHYSICAL_SIZE, check_physical_size

    for name, (lo, hi) in PHYSICAL_SIZE.items():
        for edge in (lo, hi):
            check_physical_size(PlantParams().replace(**{name: edge}))
        for beyond in (hi * 1.01, *([lo / 2] if lo else [])):
            with pytest.raises(ValueError, match=rf"^plant\.{name}=.* is outside the sizes .*; set plant\.{name} "
                                                 "within them$"):
                check_physical_size(PlantParams().replace(**{name: beyond}))


def test_at_the_edges_of_the_physical_size_the_linear_model_is_finite():
    """The sizes are where the model stays finite: at every corner that matters the linearisation is finite."""
    from fipwc_cli.model.linearize import linearize
    from fipwc_cli.model.params import PHYSICAL_SIZE

    for name, (lo, hi) in PHYSICAL_SIZE.items():
        for edge in {lo, hi} - {0.0}:
            A, B = linearize(PlantParams().replace(**{name: edge}))
            assert np.isfinite(A).all() and np.isfinite(B).all(), (name, edge)
    try:  # what the size check keeps out: a singular mass matrix or an overflow
        A, B = linearize(PlantParams().replace(L=1e-300))
        finite = np.isfinite(A).all() and np.isfinite(B).all()
    except np.linalg.LinAlgError:
        finite = False
    assert not finite
