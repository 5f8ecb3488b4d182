"""Property tests (hypothesis) on the model: symmetry, dissipation, batch = single steps."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fipwc_cli.model.dynamics import energy, xdot
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN, PlantParams

finite = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
states = st.lists(finite, min_size=6, max_size=6).map(np.array)
positive = st.floats(0.0, 30.0, allow_nan=False)
plants = st.builds(lambda k1, k2, b1, b2, b3, tpg: PlantParams(k1=k1, k2=k2, b1=b1, b2=b2, b3=b3, tip_phi_gravity=tpg),
                   positive, positive, st.floats(0, 1), st.floats(0, 1), positive, st.booleans())
SETTINGS = settings(max_examples=60, deadline=None)


@SETTINGS
@given(states, st.floats(-50, 50), plants)
def test_mirror_symmetry(x, F, p):
    np.testing.assert_allclose(xdot(-x, -F, p), -xdot(x, F, p), rtol=1e-12, atol=1e-9)


@SETTINGS
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array), plants)
def test_energy_never_increases_with_damping_and_no_force(x, p):
    dt = 1e-3
    e0 = energy(x[None], p)[0]
    y = x
    for _ in range(50):
        y = rk4_step(y, 0.0, p, dt)
        e1 = energy(y[None], p)[0]
        # RK4 itself may add energy of order (ω dt)^5 per step: with springs up to 30 N/m on these small
        # masses ω reaches ~100 rad/s, ω dt ~ 0.1, a relative 1e-7 at most; any dissipation sign error is larger
        assert e1 <= e0 + 1e-7 * max(1.0, abs(e0))
        e0 = e1


@SETTINGS
@given(st.lists(states, min_size=2, max_size=6), st.data())
def test_batch_step_equals_single_steps(xs, data):
    n = len(xs)
    x = np.stack(xs)
    draws = {k: np.array(data.draw(st.lists(positive, min_size=n, max_size=n))) for k in UNCERTAIN}
    F = np.array(data.draw(st.lists(st.floats(-20, 20), min_size=n, max_size=n)))
    p = PlantParams(**draws)
    batch = rk4_step(x, F, p, 0.01)
    for i in range(n):
        np.testing.assert_array_equal(batch[i], rk4_step(x[i], F[i], p.run(i), 0.01))
