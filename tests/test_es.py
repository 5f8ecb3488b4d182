"""agent=es: reproducible by seed, saved as an SB3 model that the batch controller evaluates exactly."""

import numpy as np
import pytest

from fipwc_cli.builders import action_function, policy_from_model, scenario_from_cfg
from fipwc_cli.train import es, es_policy
from fipwc_cli.train.run import load_info, train
from fipwc_cli.validate import compose
from tests.helpers import load_policy

TINY_ES = ["agent=es", "agent.es.generations=3", "agent.es.pairs=2", "agent.es.runs=3", "agent.es.eval_every=2",
           "train.eval_runs=3", "sim.duration=0.5", "train.progress=false", "agent.actor_layers=[4]"]


def test_es_run_is_reproducible_by_seed_and_writes_a_loadable_model(tmp_path):
    d1 = train(compose([*TINY_ES, f"train.out_dir={tmp_path / 'a'}"]))
    d2 = train(compose([*TINY_ES, f"train.out_dir={tmp_path / 'b'}"]))
    d3 = train(compose([*TINY_ES, f"train.out_dir={tmp_path / 'c'}", "seed=1"]))
    t = [(d / "theta.json").read_text() for d in (d1, d2, d3)]
    assert t[0] == t[1] and t[0] != t[2]
    header = (d1 / "evaluations.csv").read_text().splitlines()[0]
    assert header == "timesteps,mean,median,std,diverged,mean_paper,mean_no_zdot,median_paper,median_no_zdot"
    assert [r.split(",")[0] for r in (d1 / "evaluations.csv").read_text().splitlines()[1:]] == ["2", "3"]
    for f in ("model.zip", "best_model.zip", "learning_curve.png", "es_log.csv", "eval_baselines.json"):
        assert (d1 / f).stat().st_size > 0, f
    assert load_info(d1)["algo"] == "es"
    cfg = compose([*TINY_ES])
    ctrl = load_policy(str(d1 / "model.zip"), scenario_from_cfg(cfg).sim, scenario_from_cfg(cfg).reward)
    assert ctrl.features == ("state", "angles", "delta", "last_action", "time")


@pytest.mark.parametrize("method", ["openai", "cma"])
def test_es_resume_equals_an_uninterrupted_run(tmp_path, method):
    m = [f"agent.es.method={method}"]
    full = train(compose([*TINY_ES, *m, "agent.es.generations=4", f"train.out_dir={tmp_path / 'full'}"]))
    train(compose([*TINY_ES, *m, "agent.es.generations=2", f"train.out_dir={tmp_path / 'part'}"]))
    part = train(compose([*TINY_ES, *m, "agent.es.generations=4", f"train.out_dir={tmp_path / 'part'}",
                          "train.resume=true"]))
    assert (full / "theta.json").read_text() == (part / "theta.json").read_text()
    assert load_info(part)["resumed_from"] == 2
    assert load_info(part)["episodes"] == load_info(full)["episodes"] == 4 * (2 * 2) * 3 * 2  # gens·2·pairs·runs·S


def test_numpy_population_mlp_matches_the_saved_torch_actor():
    cfg = compose(["agent=es", "agent.actor_layers=[16, 8]"])
    sc = scenario_from_cfg(cfg)
    shapes = es_policy.layer_shapes(18, [16, 8])
    rng = np.random.default_rng(0)
    th = rng.normal(0, 0.4, es_policy.n_params(shapes))
    ctrl = policy_from_model(es_policy.to_sb3(th, cfg, sc, shapes), sc)
    pop = es_policy.PopulationMLP(th[None], shapes, "tanh", cfg.agent.features,
                           action_function(cfg, sc), 1000, 40)
    x = rng.normal(0, 1, (40, 6))
    ctrl.reset(40)
    f = ctrl.inputs(x)
    np.testing.assert_allclose(ctrl.actions(f), pop.actions(f), atol=1e-6)
    np.testing.assert_allclose(ctrl(x), pop(x), rtol=1e-6, atol=1e-5)


def test_centred_ranks():
    r = es.centred_ranks(np.array([3.0, -1.0, 10.0, 0.0]))
    np.testing.assert_allclose(r, [1 / 6, -0.5, 0.5, -1 / 6], rtol=1e-12)


@pytest.mark.parametrize("method", ["openai", "cma"])
def test_ask_and_tell_climb_a_toy_fitness(method):
    """The search ascends its fitness. On f(θ) = −‖θ − θ*‖² a few generations from θ = 0 move θ
    towards θ* (reversing the ES update, or CMA's sign, makes them walk away, and this fails)."""
    target = np.array([0.3, -0.2, 0.1, 0.25])
    s = {"pairs": 8, "sigma": 0.05, "lr": 0.02, "weight_decay": 0.0}
    opt = es.make_optimizer({**s, "method": method}, np.zeros(4), seed=3)
    start = np.linalg.norm(opt.theta - target)
    for _ in range(15):
        cands = opt.ask()
        opt.tell(-np.sum((cands - target) ** 2, axis=1))
    assert np.linalg.norm(opt.theta - target) < 0.5 * start



def test_relative_fitness_is_the_scaled_paired_gain_over_the_base():
    """fit_c = (1/S) Σ_s mean_r(rewards[c,s,r] − base[s,r]) / (|mean_r base[s,r]| + RELATIVE_FLOOR), by hand:
    a candidate better than the base has a positive fitness, the base itself 0 (reversing the sign fails)."""
    assert es.RELATIVE_FLOOR == 0.1
    base = np.array([[-1.0, -3.0],  # scenario 0: base cost 2 → scale 2.1
                     [-0.1, -0.1]])  # scenario 1: base cost 0.1 → scale 0.2
    rewards = np.array([[[-0.5, -2.5], [-0.1, -0.1]],  # better by 0.5 in scenario 0, equal in 1
                        [[-1.0, -3.0], [-0.2, -0.2]],  # equal in 0, worse by 0.1 in 1
                        [[-1.0, -3.0], [-0.1, -0.1]]])  # the base itself
    fit = es.relative_fitness(rewards, base)
    np.testing.assert_allclose(fit, [(0.5 / 2.1 + 0) / 2, (0 - 0.1 / 0.2) / 2, 0.0], rtol=1e-12, atol=1e-15)
    assert fit[0] > 0 > fit[1]


def test_pooled_fitness_is_the_mean_reward_over_scenarios_and_runs():
    rewards = np.array([[[-1.0, -3.0], [-0.5, -0.5]], [[0.0, -2.0], [-4.0, -6.0]]])
    np.testing.assert_allclose(es.pooled_fitness(rewards), [(-2.0 - 0.5) / 2, (-1.0 - 5.0) / 2], rtol=1e-12)


def test_relative_validation_gain_matches_the_fitness_scale():
    gain = es.relative_gain({"paper": -1.5, "no_zdot": -0.2}, {"paper": -2.0, "no_zdot": -0.1})
    assert gain == pytest.approx((0.5 / 2.1 - 0.1 / 0.2) / 2, rel=1e-12)
