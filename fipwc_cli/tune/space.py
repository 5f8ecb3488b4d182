"""Search spaces: the ``tune.space`` node of ``conf/tune/<target>.yaml`` as Optuna distributions.

Each entry ``name: {low, high[, log][, type: int][, step]}`` or ``name: {choices: [...]}`` is one
parameter. ``key`` names the config key it sets (default ``<tune.key_prefix>.<name>``), so a trial is
the composed config with those keys replaced, and the best trial is a config preset as it stands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.errors import ConfigError

SPEC_KEYS = {"key", "low", "high", "log", "type", "step", "choices"}


@dataclass(frozen=True)
class Param:
    """One tuned parameter: Optuna name, the config key it sets, and its range or choices."""

    name: str
    key: str
    kind: str  # float | int | categorical
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple | None = None

    def distribution(self):
        import optuna.distributions as D

        if self.kind == "categorical":
            return D.CategoricalDistribution(list(self.choices))
        if self.kind == "int":
            return D.IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return D.FloatDistribution(float(self.low), float(self.high), log=self.log, step=self.step)

    def clip(self, v: float) -> float | int:
        """``v`` inside the range (a Nelder-Mead step may leave it)."""
        v = min(max(float(v), float(self.low)), float(self.high))
        return round(v) if self.kind == "int" else v


def _num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def load_space(cfg: DictConfig) -> list[Param]:
    """The parameters of ``cfg.tune.space``, checked: an empty, inverted or non-finite range, a bad ``log``
    range or an unknown key is a one-line :class:`ConfigError`."""
    t = cfg.tune
    space = OmegaConf.to_container(t.space, resolve=True) if t.get("space") is not None else {}
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"tune.space of target {t.target!r} is empty; give at least one parameter "
                          f"(conf/tune/{t.target}.yaml)")
    out = []
    for name, spec in space.items():
        where = f"tune.space.{name}"
        if not isinstance(spec, dict):
            raise ConfigError(f"{where} must be a mapping like {{low: -1.0, high: 1.0}}, got {spec!r}")
        bad = sorted(set(spec) - SPEC_KEYS)
        if bad:
            raise ConfigError(f"unknown key(s) {bad} in {where}; allowed: {sorted(SPEC_KEYS)}")
        key = str(spec.get("key") or f"{t.key_prefix}.{name}")
        if OmegaConf.select(cfg, key, default="__missing__") == "__missing__" and not _open_parent(cfg, key):
            raise ConfigError(f"{where} sets config key {key!r}, which does not exist; set its `key`")
        if "choices" in spec:
            ch = spec["choices"]
            if not isinstance(ch, list) or not ch:
                raise ConfigError(f"{where}.choices must be a non-empty list, got {ch!r}")
            out.append(Param(str(name), key, "categorical", choices=tuple(ch)))
            continue
        lo, hi = spec.get("low"), spec.get("high")
        if not (_num(lo) and _num(hi)):
            raise ConfigError(f"{where} needs finite numbers low and high, got low={lo!r}, high={hi!r}")
        if lo >= hi:
            what = "empty" if lo == hi else "inverted"
            raise ConfigError(f"{where} is an {what} range [{lo}, {hi}]; low must be below high "
                              f"(e.g. {where}.low={min(lo, hi) - 1 if lo == hi else hi} {where}.high="
                              f"{max(lo, hi) + 1 if lo == hi else lo})")
        kind = "int" if spec.get("type", "float") == "int" else "float"
        if spec.get("type", "float") not in ("int", "float"):
            raise ConfigError(f"{where}.type must be int or float, got {spec['type']!r}")
        log = bool(spec.get("log", False))
        if log and lo <= 0:
            raise ConfigError(f"{where} samples log-uniformly, so low must be positive, got {lo}")
        step = spec.get("step")
        if step is not None and not (_num(step) and step > 0):
            raise ConfigError(f"{where}.step must be a positive number, got {step!r}")
        if kind == "int" and not (float(lo).is_integer() and float(hi).is_integer()):
            raise ConfigError(f"{where} is an integer range, so low and high must be integers, got [{lo}, {hi}]")
        out.append(Param(str(name), key, kind, float(lo), float(hi), log, step))
    return out


def _open_parent(cfg: DictConfig, key: str) -> bool:
    """Keys inside a free-form dict (``agent.es``, ``agent.extra``) may be new."""
    parent = key.rpartition(".")[0]
    node = OmegaConf.select(cfg, parent) if parent else None
    return parent in ("agent.es", "agent.extra") and (node is None or OmegaConf.is_dict(node))


def suggest(trial, params: list[Param]) -> dict[str, Any]:
    """Config key → the trial's value, for every parameter."""
    out = {}
    for p in params:
        if p.kind == "categorical":
            out[p.key] = trial.suggest_categorical(p.name, list(p.choices))
        elif p.kind == "int":
            out[p.key] = trial.suggest_int(p.name, int(p.low), int(p.high), log=p.log, step=int(p.step or 1))
        else:
            out[p.key] = trial.suggest_float(p.name, p.low, p.high, log=p.log, step=p.step)
    return out


def apply(cfg: DictConfig, values: dict[str, Any]) -> DictConfig:
    """A copy of ``cfg`` with the config keys in ``values`` replaced."""
    c = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    for k, v in values.items():
        OmegaConf.update(c, k, v, force_add=True)
    return c


def current(cfg: DictConfig, params: list[Param]) -> dict[str, Any] | None:
    """Optuna name → the configured value of each parameter (the baseline), or None if one lies outside
    its range or is not set."""
    out = {}
    for p in params:
        v = OmegaConf.select(cfg, p.key)
        if p.kind == "categorical":
            if v not in p.choices:
                return None
        elif not (_num(v) and p.low <= v <= p.high):
            return None
        out[p.name] = v
    return out
