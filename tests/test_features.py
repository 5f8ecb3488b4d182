"""Policy inputs: fixed wide scales, no clipping, the documented columns, and history handling."""

import math

import numpy as np
import pytest

from fipwc_cli import policy_inputs as F


def test_columns_and_scales():
    x = np.array([[0.5, -2.0, 3.5, 12.0, -7.0, 1.0]])
    xp = x - np.array([[0.01, 0.3, 0.05, -0.5, 0.0, 0.1]])
    out = F.compute(["state", "angles", "delta", "last_action", "time"], x, xp, np.array([0.25]), 250, 1000)
    assert out.shape == (1, F.dim(["state", "angles", "delta", "last_action", "time"])) == (1, 18)
    np.testing.assert_allclose(out[0, :6], x[0] / np.array([1, 1, math.pi, 10, math.pi, 10]), rtol=1e-6)
    np.testing.assert_allclose(out[0, 6:10], [math.sin(3.5), math.cos(3.5), math.sin(-7.0), math.cos(-7.0)],
                               rtol=1e-6)
    np.testing.assert_allclose(out[0, 10:16], [1.0, 3.0, 1.0, -1.0, 0.0, 0.2], rtol=1e-5, atol=1e-6)
    assert out[0, 16] == 0.25 and out[0, 17] == 0.25


def test_no_clipping_in_the_states_that_carry_the_cost():
    """A fallen, spinning pendulum on a fast cart is seen as it is (the old obs_clip saturated it)."""
    x = np.array([[30.0, 8.0, 40.0, 60.0, -45.0, -80.0]])
    out = F.compute(["state"], x, x, np.zeros(1), 0, 1000)
    np.testing.assert_allclose(out[0], x[0] / np.array(F.GROUPS["state"]), rtol=1e-6)
    assert np.abs(out).max() > 10  # beyond the old clip at 10


def test_history_starts_with_zero_delta_and_action_then_remembers():
    h = F.History(["delta", "last_action", "time"], 100)
    h.reset(2)
    x0 = np.ones((2, 6))
    f0 = h.inputs(x0)
    assert np.all(f0[:, :7] == 0) and np.all(f0[:, 7] == 0)
    h.record(x0, np.array([0.5, -0.5]))
    f1 = h.inputs(x0 + 0.01)
    np.testing.assert_allclose(f1[:, 6], [0.5, -0.5])
    assert f1[0, 7] == pytest.approx(0.01)


def test_non_finite_states_map_to_zero():
    x = np.array([[np.nan, np.inf, 0.0, 0.0, 0.0, 0.0]])
    assert np.all(np.isfinite(F.compute(["state", "angles"], x, x, np.zeros(1), 0, 10)))


@pytest.mark.parametrize("bad, msg", [([], "at least one"), (["state", "stat"], "did you mean 'state'"),
                                      (["state", "state"], "twice"), (["nope"], "unknown feature 'nope'")])
def test_bad_feature_lists(bad, msg):
    with pytest.raises(F.FeatureError, match=msg):
        F.check(bad)


def _numpy_reference(names, x, x_prev, a_prev, k, steps):
    """The inputs as plain numpy expressions (the implementation the compiled one replaced)."""
    from fipwc_cli.policy_inputs import GROUPS

    clean = lambda v: np.nan_to_num(np.asarray(v, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)  # noqa: E731
    x, xp, n = clean(x), clean(x_prev), len(x)
    cols = {"state": x / np.asarray(GROUPS["state"]),
            "angles": np.stack([np.sin(x[:, 2]), np.cos(x[:, 2]), np.sin(x[:, 4]), np.cos(x[:, 4])], axis=1),
            "delta": (x - xp) / np.asarray(GROUPS["delta"]),
            "last_action": np.asarray(a_prev, dtype=np.float64).reshape(n, 1),
            "time": np.broadcast_to(np.asarray(k, dtype=np.float64) / steps, (n,)).reshape(n, 1)}
    return np.concatenate([cols[g] for g in names], axis=1).astype(np.float32)


@pytest.mark.parametrize("names", [["state", "angles", "delta", "last_action", "time"], ["time", "angles"],
                                   ["delta", "state"]])
def test_compiled_inputs_equal_the_numpy_expressions_bit_for_bit(names):
    from fipwc_cli.policy_inputs import compute

    rng = np.random.default_rng(1)
    x = rng.normal(0, 3, (3000, 6))
    xp = x + rng.normal(0, 0.1, x.shape)
    x[3, 2], x[7, 0], xp[9, 4] = np.nan, np.inf, -np.inf
    a = rng.uniform(-1, 1, 3000)
    for k in (0, 999, rng.integers(0, 1000, 3000)):
        np.testing.assert_array_equal(compute(names, x, xp, a, k, 1000), _numpy_reference(names, x, xp, a, k, 1000))
