"""The PD presets for the paper's own setting: the textbook pole placement and the fit to the paper's PD rows
(tune.pd_paper_fit)."""


import numpy as np
import pytest

from fipwc_cli.controllers.linear import PDGains
from fipwc_cli.controllers.registry import build
from fipwc_cli.controllers.textbook import design, target_poles
from fipwc_cli.model.linearize import linearize
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.paths import controller_preset
from fipwc_cli.report.tables import PAPER_TABLE1
from fipwc_cli.transition import RewardSpec
from fipwc_cli.tune import pd_paper_fit as T

TINY = {"runs": 6, "maxfev": 8, "eval_runs": 6, "duration": 0.3, "starts": T.PAPER_STARTS[:2]}


def _sc(plant, sim, reward):
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.sim.scenario import Scenario

    return Scenario(plant, OUDisturbance(), Uncertainty(), sim, reward)


# ---------------------------------------------------------------- pd_textbook

def test_textbook_design_places_the_documented_poles_and_pushes_towards_the_lean():
    g, poles = design()
    A, _ = linearize(PlantParams())
    np.testing.assert_allclose(poles, target_poles(A), rtol=1e-6)
    wn = np.abs(poles[np.abs(poles.imag) > 1e-9])
    np.testing.assert_allclose(-poles[np.abs(poles.imag) > 1e-9].real / wn, 0.7, rtol=1e-6)  # ζ = 0.7
    assert np.isclose(poles.real.max(), -1.0)  # the cart pole
    assert g.kp_phi > 0  # towards the lean


def test_pd_textbook_preset_holds_the_designed_gains():
    conf = controller_preset("pd_textbook")
    assert conf["name"] == "pd" and conf["label"] == "pd_textbook"
    g, _ = design()
    for k, v in conf["gains"].items():
        assert v == pytest.approx(getattr(g, k), rel=1e-4), k
    # The rounded gains still place the poles within 0.1 %.
    K = PDGains(**conf["gains"]).as_K()
    A, B = linearize(PlantParams())
    poles = np.sort_complex(np.linalg.eigvals(A - B @ K.reshape(1, 6)))
    np.testing.assert_allclose(poles, np.sort_complex(target_poles(A)), rtol=1e-3)


def test_pd_paper_fit_preset_builds():
    conf = controller_preset("pd_paper_fit")
    assert conf["name"] == "pd" and conf["label"] == "pd_paper_fit" and set(conf["gains"]) == set(T.NAMES)
    assert build(conf, _sc(PlantParams(), SimParams(F_max=None), RewardSpec())).name == "pd_paper_fit"


# ---------------------------------------------------------------- the fit target

def test_paper_target_is_table_1():
    assert T.paper_target() == {"no_zdot": PAPER_TABLE1[("pd", "no_zdot")], "paper": PAPER_TABLE1[("pd", "paper")]}
    assert T.paper_target()["paper"] == (-79005.72, 132957.99)


@pytest.mark.parametrize("rows, fragment", [
    ({"paper": (-1.0, 2.0)}, "a fit target needs both scenarios (no_zdot and paper), got only ['paper']: "
                             "add --row no_zdot=MEAN,STD"),
    ({"no_zdot": (-1.0, 2.0)}, "got only ['no_zdot']: add --row paper=MEAN,STD"),
    ({}, "got only []"),
    ({"paper": (-1.0, 2.0), "no_zdot": (-1.0, 0.0)}, "the std a positive number"),
    ({"paper": (-1.0, 2.0), "no_zdot": (0.0, 1.0)}, "the mean must be a non-zero number"),
    ({"paper": (-1.0, 2.0), "no_zdot": (-1.0, 1.0), "none": (-1.0, 1.0)}, "unknown scenario(s) ['none']"),
])
def test_a_target_without_both_scenarios_is_refused(rows, fragment):
    with pytest.raises(T.TargetError) as e:
        T.check_target(rows)
    assert fragment in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(T.TargetError):
        T.fit_paper(T.Reading(), rows, **TINY)


@pytest.mark.parametrize("args, line", [
    (["--row", "paper=-79005.72,132957.99"],
     "error: a fit target needs both scenarios (no_zdot and paper), got only ['paper']: add --row no_zdot=MEAN,STD"),
    (["--runs", "0"], "error: --runs and --eval-runs must be >= 2 and --maxfev >= 1, got 0, 2000, 100; "
                      "pass e.g. --runs 150 --maxfev 100 --eval-runs 2000"),
    (["--F-max", "20,-1"], "error: --F-max takes positive numbers of newtons or none, got '-1' (e.g. --F-max 20,none)"),
])
def test_cli_refuses_bad_fit_settings_in_one_line_before_any_output(args, line, capsys):
    # the script's main() in this process: its argument checks, without an interpreter start per case
    with pytest.raises(SystemExit) as e:
        T.main(["--target", "paper", *args])
    r = capsys.readouterr()
    assert e.value.code == 2 and r.out == ""
    assert r.err.strip().splitlines() == [line]


def test_residuals_are_log_ratios():
    t = T.paper_target()
    assert np.all(T.residuals(t, t) == 0)
    doubled = {s: (2 * m, 0.5 * sd) for s, (m, sd) in t.items()}
    np.testing.assert_allclose(T.residuals(doubled, t), np.log([2, 0.5, 2, 0.5]))
    assert T.fit_loss(T.residuals(doubled, t)) == pytest.approx(4 * np.log(2) ** 2)


def test_eight_readings():
    rd = T.readings()
    assert len(rd) == len(set(rd)) == 8
    assert {r.F_max for r in rd} == {20.0, None}
    assert T.Reading(F_max=None).overrides == ("disturbance.sigma_is=diffusion uncertainty.spread=std "
                                               "sim.F_max=null")


# ---------------------------------------------------------------- the fit itself

def test_fit_on_a_tiny_budget_is_reproducible_by_seed():
    rd = T.Reading(sigma_is="stationary_std", spread="variance", F_max=None)
    a = T.fit_paper(rd, seed=1000, **TINY)
    b = T.fit_paper(rd, seed=1000, **TINY)
    assert a.gains.tobytes() == b.gains.tobytes() and a.tune_loss == b.tune_loss
    assert a.eval_stats == b.eval_stats and a.eval_residuals.tobytes() == b.eval_residuals.tobytes()
    assert a.nfev <= 2 * (TINY["maxfev"] + 6)  # a bounded number of evaluations per start (a shrink adds <= 6)
    c = T.fit_paper(rd, seed=1001, **TINY)
    assert c.tune_loss != a.tune_loss  # another tuning seed, other runs
    assert a.eval_loss == pytest.approx(T.fit_loss(a.eval_residuals))
    assert a.within_factor_2 == bool(np.all(np.abs(a.eval_residuals) <= np.log(2)))
    table = T.results_table([a, c], T.paper_target())
    assert "| **paper** |" in table and rd.label in table and table.count("\n") == 5


def test_fit_evaluates_on_the_evaluation_seed_in_chunks(monkeypatch):
    """The evaluation numbers are the plain statistics of runs 0..eval_runs-1 of seed 0, chunking aside."""
    monkeypatch.setattr(T, "EVAL_CHUNK", 4)
    scs = T.scenarios(None, duration=0.3)
    g = np.array([5.0, 0.5, 0, 0, 0, 0])
    assert T.evaluate_stats(g, scs, 0, 10) == T.pd_stats(g, scs, 0, np.arange(10))
