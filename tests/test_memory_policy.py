"""A learned policy with memory (agent=es_memory: ES over a residual on the adaptive law). The base law's
per-run filter is reset with every chunk of runs, in training's rollouts and in every evaluation, so the model
file's recorded action map gives the same numbers whatever the chunking."""

import numpy as np
import pytest

from fipwc_cli.builders import scenario_from_cfg
from fipwc_cli.controllers.action import ActionMap, ResidualMap
from fipwc_cli.controllers.base import Controller
from fipwc_cli.errors import ConfigError
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.train.checks import check_train_config
from fipwc_cli.train.run import train
from fipwc_cli.validate import compose
from tests.helpers import load_policy

TINY = ["agent=es_memory", "agent.es.generations=2", "agent.es.pairs=2", "agent.es.runs=3", "agent.es.eval_every=1",
        "train.eval_runs=3", "sim.duration=0.3", "train.progress=false", "agent.actor_layers=[4]"]


class Counter(Controller):
    """A base law with memory: its force is the number of steps since its last reset."""

    def reset(self, n):
        self.k = np.zeros(n)

    def __call__(self, x):
        self.k += 1
        return self.k.copy()


def test_a_residual_map_resets_its_base_law():
    m = ActionMap(base={"name": "counter"}, scale=2.0).function(scenario_from_cfg(compose([])).sim, Counter())
    assert isinstance(m, ResidualMap)
    m.reset(2)
    x, a = np.zeros((2, 6)), np.array([0.5, 3.0])
    np.testing.assert_array_equal(m(x, a), [2.0, 3.0])  # base 1 + 2·0.5; base 1 + 2·clip(3)
    m.reset(2)
    np.testing.assert_array_equal(m(x, a), [2.0, 3.0])


def test_memory_policy_trains_and_evaluates_the_same_in_any_chunking(tmp_path):
    d = train(compose([*TINY, f"train.out_dir={tmp_path}"]))
    sc = scenario_from_cfg(compose(["sim.duration=0.3"]))
    ctrl = load_policy(str(d / "model.zip"), sc.sim, sc.reward)
    assert ctrl._u.base.__class__.__name__ == "AdaptiveController"
    s = variant(sc, "no_zdot")
    whole = rollout(ctrl, s, 1000, np.arange(7)).reward
    parts = np.concatenate([rollout(ctrl, s, 1000, np.arange(i, min(i + 3, 7))).reward for i in range(0, 7, 3)])
    np.testing.assert_array_equal(whole, parts)


def test_sb3_agents_cannot_train_a_residual_on_a_law_with_memory():
    with pytest.raises(ConfigError, match="keeps per-run memory"):
        check_train_config(compose(["agent=ddpg", "agent.residual.base=adaptive"]))


def test_relative_fitness_needs_a_base_law():
    from fipwc_cli.train.es import es_settings

    assert es_settings(compose(["agent=es_memory"]))["fitness"] == "relative"
    with pytest.raises(ConfigError, match=r"agent\.es\.fitness=relative"):
        es_settings(compose(["agent=es_memory", "agent.residual.base=null"]))
    with pytest.raises(ConfigError, match="pooled' or 'relative'"):
        es_settings(compose(["agent=es", "+agent.es.fitness=ranked"]))


def test_a_residual_tells_an_identifying_base_the_force_really_applied():
    """The adaptive law's filter explains x_{k+1} − RK4(x_k, F_k) by the plant and the disturbances, so F_k must be
    the force the engine applied (base + residual, saturated), not the base's own request."""
    from fipwc_cli.builders import build_base_law
    from fipwc_cli.paths import controller_preset

    sc = scenario_from_cfg(compose([]))
    base = build_base_law(controller_preset("adaptive"), sc)
    m = ActionMap(base={"name": "adaptive"}, scale=5.0).function(sc.sim, base)
    m.reset(2)
    x = np.zeros((2, 6))
    x[:, 2] = [0.01, -0.02]
    u = m(x, np.array([1.0, -0.4]))
    np.testing.assert_array_equal(base.Fprev, np.clip(u, -20.0, 20.0))


def test_the_shipped_memory_policy_is_a_residual_on_the_adaptive_law():
    """shipped:memory records its base law (the adaptive law's whole config) and its ±5 N scale; it loads with
    the adaptive filter inside and resets it per chunk (the chunk-independence test above covers the mechanism)."""
    from fipwc_cli.builders import controller_from_cfg

    ctrl = controller_from_cfg(compose(["controller=memory"]))
    assert ctrl.name == "memory" and ctrl._u.scale == 5.0
    assert ctrl._u.base.__class__.__name__ == "AdaptiveController"
