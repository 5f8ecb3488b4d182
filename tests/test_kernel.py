"""The fused chunk kernel against the step-by-step path, serial against parallel, per-run gains.

Every statistic of a run must be the same bits whichever path computed it: the fused kernel is only a
faster way to do the same arithmetic.
"""

import dataclasses

import numba
import numpy as np
import pytest

from fipwc_cli.controllers.base import Controller
from fipwc_cli.controllers.linear import LinearFeedback, PDGains, pd, zero
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.threads import PARALLEL_MIN_RUNS
from fipwc_cli.transition import RewardSpec

FIELDS = ("reward", "steps", "diverged", "max_abs_phi_deg", "max_abs_theta_deg", "max_abs_z", "rms_force",
          "max_abs_force", "saturated_frac")
PD = pd(PDGains(kp_phi=2.0, kd_phi=0.2, kp_theta=1.0, kd_theta=0.1, kp_z=-0.5, kd_z=-0.5))
UNSTABLE = LinearFeedback(np.array([0, 0, -5e3, 0, -5e3, 0]), "unstable")


def scenario(F_max=20.0, duration=1.0, zdot=True, bound=1e9):
    d = OUDisturbance()
    d = dataclasses.replace(d, zdot=dataclasses.replace(d.zdot, enabled=zdot))
    return Scenario(PlantParams(), d, Uncertainty(), SimParams(duration=duration, F_max=F_max),
                    RewardSpec(bound=bound))


def same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


class Callable(Controller):
    """A linear law the engine can only call per step (no kernel_gains): the step-by-step path."""

    def __init__(self, law):
        self.law, self.name = law, law.name

    def __call__(self, x):
        return self.law(x)


def scenario_with_y0():
    """OU processes that start away from 0 on every channel (mu too): the fused kernel's initial OU state must
    be each channel's own (a mutation that read the wrong y0 survived the other cases)."""
    d = OUDisturbance()
    d = dataclasses.replace(d, zdot=dataclasses.replace(d.zdot, y0=0.01, mu=0.002),
                            phidot=dataclasses.replace(d.phidot, y0=-0.02, mu=0.01),
                            thetadot=dataclasses.replace(d.thetadot, y0=0.03, mu=-0.01))
    return Scenario(PlantParams(), d, Uncertainty(), SimParams(duration=1.0), RewardSpec())


@pytest.mark.parametrize("ctrl, sc", [
    (PD, scenario_with_y0()),
    (PD, scenario()),
    (PD, scenario(F_max=0.5)),  # mostly saturated
    (PD, scenario(F_max=None)),  # no limit
    (zero(), scenario(zdot=False)),
    (UNSTABLE, scenario(F_max=None, duration=2.0)),  # every run diverges, at different steps
    (PD, scenario(bound=5.0)),  # a tight bound: some runs diverge, some do not
])
def test_fused_kernel_equals_step_by_step(ctrl, sc):
    runs = np.arange(3, 40)
    fused = rollout(ctrl, sc, 4, runs)
    stepped = rollout(ctrl, sc, 4, runs, fused=False)
    same(fused, stepped)
    same(fused, rollout(Callable(ctrl), sc, 4, runs))
    if ctrl is UNSTABLE:
        assert fused.diverged.all() and len(set(fused.steps)) > 1
    if sc.reward.bound == 5.0:
        assert 0 < fused.diverged.sum() < len(runs)


def test_per_run_gains_equal_one_law_per_run():
    """A population of PD laws (K per row) in one fused call equals each law alone on the same runs."""
    Ks = np.stack([PD.K * s for s in (0.5, 1.0, 2.0)])
    sc, runs = scenario(), np.arange(6)
    both = rollout(LinearFeedback(np.repeat(Ks, len(runs), axis=0), "population"), sc, 2, np.tile(runs, 3))
    for j, K in enumerate(Ks):
        alone = rollout(LinearFeedback(K, "pd"), sc, 2, runs)
        np.testing.assert_array_equal(both.reward[j * 6:(j + 1) * 6], alone.reward)


def test_parallel_kernels_equal_serial(monkeypatch):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here")
    import fipwc_cli.kernel as kernel

    chosen = []
    import fipwc_cli.threads as threads

    monkeypatch.setattr(threads, "spare_core", lambda: True)  # parallel steps whatever the machine's load
    real = kernel.Chunk._parallel_steps
    monkeypatch.setattr(kernel.Chunk, "_parallel_steps", lambda self: chosen.append(real(self)) or chosen[-1])
    runs = np.arange(PARALLEL_MIN_RUNS + 7)
    sc = scenario(duration=0.3, bound=5.0)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial, serial_steps = rollout(PD, sc, 9, runs), rollout(Callable(PD), sc, 9, runs)
        numba.set_num_threads(2)
        parallel, parallel_steps = rollout(PD, sc, 9, runs), rollout(Callable(PD), sc, 9, runs)
    finally:
        numba.set_num_threads(old)
    same(serial, parallel)
    same(serial_steps, parallel_steps)
    same(serial, serial_steps)
    assert chosen == [False, True]  # the step-by-step runs: serial with 1 thread, parallel with 2


@pytest.mark.parametrize("on", [(True, False, True), (False, True, False), (True, True, False)])
def test_recorded_disturbances_are_the_ou_processes_of_the_numpy_reference(on):
    """The kernel's OU update against OUDisturbance.paths (plain numpy) on the same normals, with channels
    switched on and off in different patterns and nonzero start and mean: each channel keeps its own mask
    (a mutation that swapped the φ̇ and θ̇ masks survived the equality tests of the two engine paths)."""
    from fipwc_cli.disturbances import draw_runs

    base = scenario_with_y0()
    d = base.disturbance
    d = dataclasses.replace(d, **{name: dataclasses.replace(getattr(d, name), enabled=e)
                                  for name, e in zip(("zdot", "phidot", "thetadot"), on, strict=True)})
    sc = dataclasses.replace(base, disturbance=d)
    runs = np.arange(4)
    res = rollout(PD, sc, 3, runs, record=True)
    _, oxi = draw_runs(3, runs, sc.sim.steps)
    np.testing.assert_array_equal(res.trajectory["disturbance"], d.paths(oxi, sc.sim.dt))
    assert [bool(np.any(res.trajectory["disturbance"][:, :, j])) for j in range(3)] == list(on)
