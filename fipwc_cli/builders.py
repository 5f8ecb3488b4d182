"""From a composed config to the objects that run: scenario, controller, action map (one home for each).

The schemas (:mod:`fipwc_cli.config`) type the keys; these builders re-validate the values (NaN, signs)
through the domain dataclasses' own checks and raise :class:`~fipwc_cli.errors.ConfigError` with a one-line
message that names the key and the fix. The Gymnasium env takes the same config groups as arguments
(:func:`scenario_from_arguments`), so ``gymnasium.make(..., disturbance="no_zdot")`` and
``fipwc mc disturbance=no_zdot`` build the same scenario.
"""

from __future__ import annotations

import dataclasses
import functools
import math

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.errors import ConfigError
from fipwc_cli.sim.scenario import Scenario


def _wrap(prefix: str, fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError) as e:
        msg = str(e)
        raise ConfigError(msg if prefix in msg else f"{prefix}: {msg}") from None


def build_plant(cfg: DictConfig):
    from fipwc_cli.model.params import PlantParams, check_physical_size

    d = OmegaConf.to_container(cfg.plant, resolve=True)
    try:
        plant = PlantParams(**d)
        check_physical_size(plant)
        return plant
    except ValueError as e:
        raise ConfigError(str(e)) from None


def build_sim(cfg: DictConfig):
    from fipwc_cli.model.params import SimParams

    s = cfg.sim
    return _wrap("sim", SimParams, dt=float(s.dt), duration=float(s.duration),
                 F_max=None if s.F_max is None else float(s.F_max))


def build_reward(cfg: DictConfig):
    from fipwc_cli.transition import RewardSpec

    r = cfg.sim.reward
    return _wrap("sim.reward", RewardSpec, weights=tuple(float(w) for w in r.weights),
                 force_weight=float(r.force_weight), bound=float(r.bound),
                 diverged_reward=float(r.diverged_reward))


_UNIT_SCALE = {"m/s": 1.0, "rad/s": 1.0, "deg/s": math.pi / 180.0}


def build_disturbance(cfg: DictConfig):
    from fipwc_cli.disturbances import OUChannel, OUDisturbance

    d = cfg.disturbance
    chans = {}
    for name in ("zdot", "phidot", "thetadot"):
        c = d[name]
        if c.units not in _UNIT_SCALE:
            raise ConfigError(f"disturbance.{name}.units must be one of {sorted(_UNIT_SCALE)}, got {c.units!r}")
        k = _UNIT_SCALE[c.units]
        chans[name] = _wrap(f"disturbance.{name}", OUChannel, kappa=float(c.kappa), sigma=float(c.sigma) * k,
                            mu=float(c.mu) * k, y0=float(c.y0) * k, enabled=bool(c.enabled))
    return _wrap("disturbance", OUDisturbance, sigma_is=d.sigma_is, discretization=d.discretization, **chans)


def build_uncertainty(cfg: DictConfig):
    from fipwc_cli.disturbances import Uncertainty

    u = cfg.uncertainty
    return _wrap("uncertainty", Uncertainty, enabled=bool(u.enabled), spread=u.spread, scale=float(u.scale))


def scenario_from_cfg(cfg: DictConfig) -> Scenario:
    """The scenario of a composed config (plant, disturbance, uncertainty, sim and its reward)."""
    sc = Scenario(plant=build_plant(cfg), disturbance=build_disturbance(cfg), uncertainty=build_uncertainty(cfg),
                  sim=build_sim(cfg), reward=build_reward(cfg))
    _check_reward_is_finite(sc)
    return sc


def _check_reward_is_finite(sc: Scenario) -> None:
    """Refuse weights that can overflow a run's return: every state of a live run is within ``bound``, so
    ``|return| ≤ steps · (Σ wᵢ bound² + w_F F²) + |diverged_reward|`` with F ≤ F_max (or ``bound`` without a limit).
    Weights of 1e308 used to reach the results' finiteness guard, which called it a bug."""
    r, sim = sc.reward, sc.sim
    force = sim.F_max if sim.F_max is not None else r.bound
    try:
        worst = sim.steps * (sum(r.weights) * r.bound * r.bound + r.force_weight * force * force)
    except OverflowError:
        worst = math.inf
    if not worst + abs(r.diverged_reward) < 1e300:
        raise ConfigError(f"sim.reward.weights={list(r.weights)} and force_weight={r.force_weight:g} with "
                          f"sim.reward.bound={r.bound:g} over {sim.steps:,} steps can overflow a run's reward "
                          f"(float64); lower the weights or sim.reward.bound")


def controller_from_cfg(cfg: DictConfig, sc: Scenario | None = None):
    """The controller of a composed config, for its scenario (:mod:`fipwc_cli.controllers.registry`)."""
    from fipwc_cli.controllers.registry import build

    return build(OmegaConf.to_container(cfg.controller, resolve=True), sc or scenario_from_cfg(cfg))


def build_base_law(conf: dict, sc: Scenario):
    """A residual policy's base law from its recorded controller config."""
    from fipwc_cli.controllers.registry import build

    return build(dict(conf), sc)


def action_map(cfg: DictConfig):
    """The :class:`~fipwc_cli.controllers.action.ActionMap` of ``cfg.agent`` (base law resolved to its config)."""
    from fipwc_cli.controllers.action import ActionMap
    from fipwc_cli.paths import controller_preset

    r = cfg.agent.residual
    if r.base is None:
        # The policy's own bound travels with it: evaluating under another sim.F_max (or none) keeps it.
        # Trained with no limit (sim.F_max=null), a plain policy's unit action is DEFAULT_ACTION_SCALE (20 N).
        from fipwc_cli.model.params import DEFAULT_ACTION_SCALE

        return ActionMap(scale=float(DEFAULT_ACTION_SCALE if cfg.sim.F_max is None else cfg.sim.F_max))
    base = controller_preset(str(r.base), cfg.get("out_dir"))
    base.setdefault("label", str(r.base))
    return ActionMap(base=base, scale=float(r.scale))


def action_function(cfg: DictConfig, sc: Scenario):
    """``u(x, a)`` of ``cfg.agent``'s action map, its base law built."""
    amap = action_map(cfg)
    return amap.function(sc.sim, None if amap.base is None else build_base_law(amap.base, sc))


# -- the env's arguments ---------------------------------------------------------------------------------

GROUPS = ("plant", "disturbance", "uncertainty", "sim")


def _flatten(prefix: str, d: dict) -> list[str]:
    out = []
    for k, v in d.items():
        key = f"{prefix}.{k}"
        if isinstance(v, dict):
            out += _flatten(key, v)
        else:
            out.append(f"{key}={'null' if v is None else OmegaConf.to_yaml(v).strip() if isinstance(v, list) else v}")
    return out


def scenario_from_arguments(plant=None, disturbance=None, uncertainty=None, sim=None, reward=None) -> Scenario:
    """The env's scenario from its keyword arguments: per config group a preset name (``"no_zdot"``), a dict
    of overrides of the default preset (``{"F_max": None}``), the domain dataclass itself, or None (the default
    preset); ``reward`` a dict of ``sim.reward`` overrides or a :class:`~fipwc_cli.transition.RewardSpec`.
    Names and dicts are composed as the CLI composes them, so they get its one-line errors."""
    given = {"plant": plant, "disturbance": disturbance, "uncertainty": uncertainty, "sim": sim}
    overrides: list[str] = []
    objects = {}
    for g, v in given.items():
        if isinstance(v, str):
            overrides.append(f"{g}={v}")
        elif isinstance(v, dict):
            overrides += _flatten(g, v)
        elif v is not None:
            objects[g] = v
    if isinstance(reward, dict):
        overrides += _flatten("sim.reward", reward)
    elif reward is not None:
        objects["reward"] = reward
    if overrides:
        base = _composed_scenario(tuple(overrides))
    else:  # the domain dataclasses' defaults are the paper's values, as the default presets are
        from fipwc_cli.disturbances import OUDisturbance, Uncertainty
        from fipwc_cli.model.params import PlantParams, SimParams
        from fipwc_cli.transition import RewardSpec

        base = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(), RewardSpec())
    return dataclasses.replace(base, **objects)


@functools.lru_cache(maxsize=32)
def _composed_scenario(overrides: tuple[str, ...]) -> Scenario:
    from fipwc_cli.composition import compose

    return scenario_from_cfg(compose(list(overrides)))


def policy_from_model(model, sc: Scenario, source: str = ""):
    """An in-memory SB3 model's actor as a batch controller for scenario ``sc`` (training's evaluations)."""
    from fipwc_cli.controllers.policy import controller_from_model

    return controller_from_model(model, sc.sim, sc.reward, source=source, build_base=lambda c: build_base_law(c, sc))
