"""The controller contract (fipwc_cli/controllers/base.py): every registered kind honours it, the engine and the
wrappers call its hooks without asking, and a residual on a law with memory tells that law the force applied."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers.action import ResidualMap
from fipwc_cli.controllers.base import Controller, Hooks, has_memory
from fipwc_cli.controllers.registry import CONTROLLERS
from fipwc_cli.errors import ConfigError, ControllerError
from fipwc_cli.train.checks import check_train_config
from fipwc_cli.transition import saturate
from fipwc_cli.validate import compose

PKG = Path(__file__).resolve().parents[1] / "fipwc_cli"
CONF = PKG.parent / "conf" / "controller"
HOOKS = {n for n in vars(Hooks) if not n.startswith("_")} | {"identifies", "record", "history", "schedule"}
# Every preset of the controller group, with the kind it composes to.
PRESETS = {p.stem: str(compose([f"controller={p.stem}"]).controller.name) for p in sorted(CONF.glob("*.yaml"))}


def test_every_kind_has_a_preset_of_its_own_name():
    assert set(CONTROLLERS) <= set(PRESETS), sorted(set(CONTROLLERS) - set(PRESETS))


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_builds_a_controller_that_honours_the_contract(preset):
    cfg = compose([f"controller={preset}", *(["controller.path=shipped:ddpg"] if preset == "policy" else [])])
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    kind = CONTROLLERS[PRESETS[preset]]
    assert isinstance(ctrl, Controller)
    if kind.memory:  # the registry's flag (train/checks.py refuses SB3 residuals on such a base) is true
        assert has_memory(ctrl)
    if not kind.learned:  # a classical law has memory exactly when the registry says so
        assert has_memory(ctrl) == kind.memory
    assert ctrl.kernel_gains is None or np.shape(ctrl.kernel_gains)[-1] == 6
    assert isinstance(ctrl.run_stats(), dict) and isinstance(ctrl.estimates(), dict)
    if ctrl.identifies:
        assert set(ctrl.estimates()) == {"k1", "k2", "b1", "b2", "b3"}
    x = np.zeros((2, 6))
    x[1, 2] = 0.05
    ctrl.bind_plant(sc.uncertainty.apply(sc.plant, np.zeros((2, 5))))
    ctrl.bind_disturbance(np.zeros((2, sc.sim.steps, 3)))
    ctrl.reset(2)
    u = np.asarray(ctrl(x))
    assert u.shape == (2,) and np.all(np.isfinite(u))
    ctrl.applied(u)


def test_a_builder_that_returns_something_else_is_refused_in_one_line(monkeypatch):
    from fipwc_cli.controllers import registry

    kind = registry.CONTROLLERS["zero"]
    monkeypatch.setitem(registry.CONTROLLERS, "zero", type(kind)(**{**vars(kind), "build": lambda c, s: object()}))
    cfg = compose(["controller=zero"])
    with pytest.raises(ControllerError, match=r"not a fipwc_cli\.controllers\.base\.Controller; subclass it"):
        controller_from_cfg(cfg, scenario_from_cfg(cfg))


def _last_force(law) -> np.ndarray:
    """The force a law with memory believes was applied at its last step."""
    return law.Fprev.copy()


@pytest.mark.parametrize("base", ["adaptive", "mpc", "mpc_hybrid", "mpc_adaptive", "drift_law"])
def test_a_residual_tells_its_base_law_the_force_really_requested(base):
    """The residual adds ±5 N to the base's own force; the base must take the sum (saturated) as its last force,
    and an MPC that identifies the plant must pass it on to its filter too."""
    ovs = ["controller=mpc", "controller.plant=adaptive"] if base == "mpc_adaptive" else [f"controller={base}"]
    cfg = compose(ovs)
    sc = scenario_from_cfg(cfg)
    law = controller_from_cfg(cfg, sc)
    res = ResidualMap(law, 5.0)
    res.reset(2)
    x = np.array([[0.0, 0.0, 0.3, 0.0, -0.2, 0.0], [0.0, 0.1, -0.02, 0.0, 0.01, 0.0]])
    own = np.asarray(law(x.copy())).copy()
    law.reset(2)
    u = res(x.copy(), np.array([1.0, -0.4]))
    np.testing.assert_allclose(u - own, [5.0, -2.0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(_last_force(law), saturate(u, sc.sim.F_max))
    if base == "mpc_adaptive":
        np.testing.assert_array_equal(law.adaptive.Fprev, saturate(u, sc.sim.F_max))


def test_a_residual_on_a_learned_policy_is_refused_in_one_line():
    with pytest.raises(ConfigError, match="must be a classical law") as e:
        check_train_config(compose(["agent=es_memory", "agent.residual.base=memory"]))
    assert "\n" not in str(e.value)


def _hook_probes(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("hasattr", "getattr"):
            if len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) and node.args[1].value in HOOKS:
                yield node.lineno, node.args[1].value


def test_no_hook_is_looked_up_by_name_outside_the_contract():
    found = {f"{p.relative_to(PKG)}:{ln}": h for p in PKG.rglob("*.py") if p.name != "base.py"
             for ln, h in _hook_probes(ast.parse(p.read_text(encoding="utf-8")))}
    assert not found, f"hasattr/getattr on controller hooks: {found}"


def test_the_probe_finds_a_hook_lookup():
    # The scan above must be able to fail.
    assert list(_hook_probes(ast.parse("if hasattr(c, 'reset'):\n    c.reset(2)\n"))) == [(1, "reset")]


def test_a_residual_forwards_the_oracle_plant_the_disturbance_and_the_counts_to_its_base():
    """Through a policy's action map to its base law: an MPC oracle under a residual sees the chunk's drawn plant
    and reports its solver counts (a map that dropped a hook would leave the oracle blind or the counts at 0)."""
    cfg = compose(["controller=mpc_oracle"])
    sc = scenario_from_cfg(cfg)
    law = controller_from_cfg(cfg, sc)
    res = ResidualMap(law, 5.0)
    p = sc.uncertainty.apply(sc.plant, np.random.default_rng(0).normal(size=(2, 5)))
    res.bind_plant(p)
    np.testing.assert_array_equal(law.bound_theta[:, 0], p.k1)
    seen = []
    law.bind_disturbance = seen.append  # the base's hook, observed
    res.bind_disturbance(np.ones((2, 3, 3)))
    assert len(seen) == 1 and seen[0].shape == (2, 3, 3)
    res.reset(2)
    res(np.zeros((2, 6)), np.zeros(2))
    assert res.run_stats().keys() == law.run_stats().keys() and res.run_stats()["solves"].sum() == 2
    adaptive = controller_from_cfg(compose(["controller=adaptive"]), sc)
    assert set(ResidualMap(adaptive, 5.0).estimates()) == {"k1", "k2", "b1", "b2", "b3"}
