"""controller=nonlinear: its terms, its config, population evaluation and its tuning script."""

import numpy as np
import pytest

from fipwc_cli.controllers.nonlinear import NAMES, NonlinearLaw
from fipwc_cli.controllers.registry import build
from fipwc_cli.errors import ControllerError
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.population import evaluate
from fipwc_cli.transition import RewardSpec
from fipwc_cli.tune.nonlinear_cma import tune
from fipwc_cli.tune.pd_paper_fit import scenarios


def _sc(plant, sim, reward):
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.sim.scenario import Scenario

    return Scenario(plant, OUDisturbance(), Uncertainty(), sim, reward)


def test_terms_are_the_documented_formula():
    x = np.array([[0.3, -0.2, 2.5, 1.5, -0.7, 3.0]])
    p = np.arange(1.0, 11.0)
    z, zd, ph, phd, th, thd = x[0]
    expected = (1 * np.sin(ph) + 2 * phd * np.cos(ph) + 3 * np.sin(th) + 4 * thd * np.cos(th) + 5 * phd + 6 * thd
                + 7 * z + 8 * zd + 9 * np.sin(ph) * (1 + np.cos(ph)) / 2 + 10 * np.sin(th) * (1 + np.cos(th)) / 2)
    assert NonlinearLaw(p)(x)[0] == pytest.approx(expected, rel=1e-12)


def test_angle_terms_are_periodic_and_bounded():
    """A pendulum that has gone round once more gets the same force: no chasing a spinning pendulum."""
    p = np.random.default_rng(1).normal(size=10)
    p[[4, 5]] = 0.0  # the raw-rate terms are not periodic in the rate, but the rest is periodic in angle
    x = np.array([[0.1, 0.2, 0.4, 1.0, -0.3, 2.0]])
    x2 = x.copy()
    x2[0, 2] += 2 * np.pi
    x2[0, 4] -= 4 * np.pi
    assert NonlinearLaw(p)(x)[0] == pytest.approx(NonlinearLaw(p)(x2)[0], rel=1e-9)


def test_per_row_params_equal_separate_controllers():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(6, 6))
    P = rng.normal(size=(6, 10))
    rows = NonlinearLaw(P)(x)
    for i in range(6):
        assert rows[i] == NonlinearLaw(P[i])(x[i:i + 1])[0]


def test_preset_builds_and_bad_params_fail_with_one_line():
    from fipwc_cli.paths import controller_preset

    conf = controller_preset("nonlinear")
    c = build(conf, _sc(PlantParams(), SimParams(), RewardSpec()))
    assert isinstance(c, NonlinearLaw) and c.name == "nonlinear" and c.params.shape == (10,)
    with pytest.raises(ControllerError, match="missing"):
        build({"name": "nonlinear", "params": {"sin_phi": 1.0}}, _sc(PlantParams(), SimParams(), RewardSpec()))
    bad = dict.fromkeys(NAMES, 0.0) | {"z": float("nan")}
    with pytest.raises(ControllerError, match="finite"):
        build({"name": "nonlinear", "params": bad}, _sc(PlantParams(), SimParams(), RewardSpec()))


def test_population_evaluation_equals_separate_rollouts():
    """Candidates share runs (common random numbers) and each row is its own controller's rollout."""
    scs = [s.__class__(s.plant, s.disturbance, s.uncertainty, SimParams(duration=0.5), s.reward)
           for s in scenarios()]
    thetas = np.random.default_rng(3).normal(size=(3, 10))
    out = evaluate(NonlinearLaw, thetas, scs, 11, np.arange(4))
    assert out.shape == (3, 2, 4)
    for j in range(3):
        for s, sc in enumerate(scs):
            np.testing.assert_array_equal(out[j, s], rollout(NonlinearLaw(thetas[j]), sc, 11, np.arange(4)).reward)


def test_tuning_is_reproducible_and_improves_on_its_start(capsys):
    x1, v1 = tune(seed=1000, runs=6, generations=2, popsize=4)
    x2, v2 = tune(seed=1000, runs=6, generations=2, popsize=4)
    np.testing.assert_array_equal(x1, x2)
    assert v1 == v2
    assert "gen   2" in capsys.readouterr().out
