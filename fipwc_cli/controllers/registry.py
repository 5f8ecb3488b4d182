"""Every kind of controller, in one table: name → config schema, builder and kind (classical or learned).

Every controller subclasses :class:`fipwc_cli.controllers.base.Controller` (the contract: states (N, 6) →
requested forces (N,) [N], positive towards +z, and the hooks the engine calls); a kind with ``memory=True``
overrides its ``reset(n)``, called before the first step of every chunk of n runs (tests/test_contract.py).

Adding a controller is one module (the law, its schema dataclass and ``build(conf, scenario)``), one
entry in :data:`CONTROLLERS` and one preset YAML in ``conf/controller/`` whose defaults list names the schema
(``defaults: [<name>_schema, _self_]``). The schema is registered with Hydra's ConfigStore per option of the
``controller`` group (:func:`fipwc_cli.config.register_configs`), so a wrong key fails at composition; the
report reads the kind from a study's stored identity (its ``controller.name``), never from its label.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from fipwc_cli.controllers import (
    adaptive,
    ce_planner,
    ce_student,
    clairvoyant,
    drift_law,
    linear,
    mpc,
    nonlinear,
    policy,
)
from fipwc_cli.controllers.base import Controller
from fipwc_cli.errors import ControllerError


@dataclass(frozen=True)
class ControllerKind:
    """One kind of controller.

    Attributes:
        name: the ``controller.name`` value.
        schema: a dataclass typing the keys of the ``controller`` node (``name``, ``label`` and its own).
        build: ``build(conf: dict, scenario) → controller``; ``conf`` is the plain dict of the node, the
            scenario a :class:`~fipwc_cli.sim.scenario.Scenario` (nominal plant, disturbances, prior, sim, reward).
        learned: a trained policy (Table 1's learned rows) rather than a classical law.
        title: its name in tables ("PD", "LQR").
        memory: it keeps per-run state between steps (reset with each chunk of runs, ``reset(n)``).
    """

    name: str
    schema: type
    build: Callable[[dict, Any], Any]
    learned: bool = False
    title: str = ""
    memory: bool = False

    @property
    def keys(self) -> set[str]:
        return {f.name for f in fields(self.schema)}


def _policy(conf: dict, sc):
    return policy.build_policy(conf, sc, build_base=lambda base: build(base, sc))


CONTROLLERS: dict[str, ControllerKind] = {k.name: k for k in (
    ControllerKind("zero", linear.ZeroConf, linear.build_zero, title="Zero force"),
    ControllerKind("pd", linear.PDConf, linear.build_pd, title="PD"),
    ControllerKind("lqr", linear.LQRConf, linear.build_lqr, title="LQR"),
    ControllerKind("nonlinear", nonlinear.NonlinearConf, nonlinear.build_nonlinear, title="Nonlinear feedback"),
    ControllerKind("adaptive", adaptive.AdaptiveConf, adaptive.build_adaptive, title="Adaptive (classical)",
                   memory=True),
    ControllerKind("mpc", mpc.MPCConf, mpc.build_mpc, title="MPC", memory=True),
    ControllerKind("mpc_hybrid", mpc.MPCHybridConf, mpc.build_mpc, title="MPC (hybrid)", memory=True),
    ControllerKind("policy", policy.PolicyConf, _policy, learned=True, title="DRL"),
    ControllerKind("drift_law", drift_law.DriftLawConf, drift_law.build, title="Nonlinear + drift observer",
                   memory=True),
    ControllerKind("ce_ilqr", ce_planner.CEPlannerConf, ce_planner.build, title="CE iLQR planner", memory=True),
    ControllerKind("ce_student", ce_student.CEStudentConf, ce_student.build, learned=True,
                   title="CE student (distilled planner)", memory=True),
    ControllerKind("clairvoyant", clairvoyant.ClairvoyantConf, clairvoyant.build_clairvoyant, title="Clairvoyant bound",
                   memory=True),
)}


def kind_of(name: str) -> ControllerKind:
    """The registry entry of ``controller.name`` ``name`` (one-line error naming the choices)."""
    if name not in CONTROLLERS:
        raise ControllerError(f"unknown controller {name!r}; choose one of {sorted(CONTROLLERS)} "
                              f"(e.g. --controller pd or controller=lqr)")
    return CONTROLLERS[name]


def default_label(conf: dict[str, Any]) -> str:
    """The controller's name in results: its ``label``, else the kind, else (policies) the model's run folder."""
    if conf.get("label"):
        return str(conf["label"])
    if conf.get("name") == "policy":
        return policy.policy_label(conf.get("path"))
    return str(conf.get("name"))


def build(conf: dict[str, Any], sc):
    """Build the controller described by ``conf`` (a plain dict of the ``controller`` node) for scenario ``sc``.

    Each kind accepts only its own keys; anything else is an error naming the key, so a typo never silently
    falls back to a default.
    """
    k = kind_of(conf.get("name"))
    extra = set(conf) - k.keys
    if extra:
        raise ControllerError(f"unknown key(s) {sorted(extra)} for controller {k.name!r}; "
                              f"allowed: {sorted(k.keys - {'name'})}")
    ctrl = k.build(conf, sc)
    if not isinstance(ctrl, Controller):
        raise ControllerError(f"controller {k.name!r} built a {type(ctrl).__name__}, which is not a "
                              f"fipwc_cli.controllers.base.Controller; subclass it (its hooks are no-ops by default)")
    ctrl.name = default_label(conf)
    return ctrl
