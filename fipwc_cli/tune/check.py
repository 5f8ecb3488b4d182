"""Up-front checks of a ``fipwc tune`` config: everything that can be refused is refused before Hydra
creates a folder or Optuna a database (one-line :class:`ConfigError`, exit code 2)."""

from __future__ import annotations

from omegaconf import DictConfig

from fipwc_cli.errors import ConfigError
from fipwc_cli.tune import CONTROLLER_TARGETS, TARGETS

SAMPLERS = ("tpe", "random", "nelder_mead")
PRUNERS = ("none", "median", "halving", "threshold")
EVALUATION_SEED = 0  # `fipwc mc` and `fipwc compare`'s default study seed: never tuned on


def check_tune_config(cfg: DictConfig) -> None:
    """Domain checks of ``cfg.tune`` and of what a trial will run (module docstring)."""
    from fipwc_cli.paths import check_writable
    from fipwc_cli.tune.space import load_space
    from fipwc_cli.tune.storage import check_storage, storage_url

    t = cfg.get("tune")
    if t is None:
        raise ConfigError("no tune target; run `fipwc tune TARGET` with TARGET one of " + ", ".join(TARGETS))
    if t.target not in TARGETS:
        raise ConfigError(f"unknown tune target {t.target!r}; choose one of {', '.join(TARGETS)}")
    for key in ("trials", "runs", "n_jobs", "startup_trials"):
        v = t.get(key)
        if not (isinstance(v, int) and not isinstance(v, bool) and v > 0):
            raise ConfigError(f"tune.{key} must be a positive integer, got {v!r}")
    if int(t.runs) < 2 and t.objective == "paper":
        raise ConfigError(f"tune.objective=paper needs a standard deviation: tune.runs >= 2, got {t.runs}")
    if not (isinstance(t.worker, int) and t.worker >= 0):
        raise ConfigError(f"tune.worker must be a non-negative integer, got {t.worker!r}")
    _check_seed(cfg)
    if t.sampler not in SAMPLERS:
        raise ConfigError(f"tune.sampler must be one of {', '.join(SAMPLERS)}, got {t.sampler!r}")
    if t.pruner not in PRUNERS:
        raise ConfigError(f"tune.pruner must be one of {', '.join(PRUNERS)}, got {t.pruner!r}")
    if t.pruner == "threshold" and t.get("pruner_threshold") is None:
        raise ConfigError("tune.pruner=threshold needs tune.pruner_threshold (a validation mean, e.g. -300)")
    if t.objective not in ("mean", "paper") or (t.objective == "paper" and t.target != "pd"):
        raise ConfigError(f"tune.objective must be mean{' or paper' if t.target == 'pd' else ''} for target "
                          f"{t.target!r}, got {t.objective!r}")
    from fipwc_cli.sim.scenario import VARIANTS

    bad = [s for s in t.scenarios if s not in VARIANTS]
    if bad or not t.scenarios:
        raise ConfigError(f"tune.scenarios must be a non-empty list of {list(VARIANTS)}, got {list(t.scenarios)}")
    if t.objective == "paper" and sorted(t.scenarios) != sorted(VARIANTS):
        raise ConfigError("tune.objective=paper fits both of the paper's PD rows: tune.scenarios=[paper,no_zdot]")
    params = load_space(cfg)
    if t.sampler == "nelder_mead" and any(p.kind != "float" for p in params):
        raise ConfigError("tune.sampler=nelder_mead searches continuous parameters only; use tune.sampler=tpe "
                          "for integer or categorical ones")
    check_storage(storage_url(cfg))
    check_writable(str(t.out_dir), "tune.out_dir")
    _check_preset_name(cfg)
    _check_presets_writable(cfg)
    _check_preset_name(cfg)
    if t.target in CONTROLLER_TARGETS:
        from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg

        controller_from_cfg(cfg, scenario_from_cfg(cfg))
    else:
        from fipwc_cli.train.checks import check_train_config

        check_train_config(cfg)


def shipped_presets() -> set[str]:
    """The names a tuning result may never take: every controller and agent preset of the package's conf/ and
    every controller kind and algorithm of the registries (derived, so a new preset is protected at once)."""
    from fipwc_cli.algorithms import ALGORITHMS
    from fipwc_cli.controllers.registry import CONTROLLERS
    from fipwc_cli.paths import conf_dir

    presets = {p.stem for g in ("controller", "agent") for p in (conf_dir() / g).glob("*.yaml")}
    return {*CONTROLLERS, *ALGORITHMS, *presets}


def _check_preset_name(cfg: DictConfig) -> None:
    """The preset is a new name, written outside the package: Hydra searches the package's conf/ before
    ``<out_dir>/conf``, so a preset named like a shipped one would be shadowed by it (used in silence)."""
    from pathlib import Path

    from fipwc_cli.paths import conf_dir

    t = cfg.tune
    name = str(t.preset).strip()
    if not name or "/" in name or name.startswith("."):
        raise ConfigError(f"tune.preset={t.preset!r} is not a preset name; pass e.g. tune.preset={t.target}_mine")
    if name in shipped_presets():
        raise ConfigError(f"tune.preset={name!r} would replace a shipped preset (conf/controller or conf/agent of "
                          f"fipwc has {name}.yaml, which would shadow yours); choose a new name, e.g. "
                          f"tune.name={t.target}_mine (the preset is then {t.target}_mine_tuned) or "
                          f"tune.preset={name}_mine")
    root, pkg = Path(str(preset_root(cfg))).resolve(), conf_dir().resolve()
    if root == pkg or pkg in root.parents:
        raise ConfigError(f"tune.preset_dir={preset_root(cfg)} is fipwc's own conf/ folder: presets are never "
                          f"written into the package; pass --out DIR (presets go to DIR/conf) or leave tune.preset_dir")


def _check_presets_writable(cfg: DictConfig) -> None:
    """The preset file(s) the study ends with can be written, checked before the first trial."""
    import os

    from fipwc_cli.paths import check_writable

    t = cfg.tune
    root = preset_root(cfg)
    groups = ["controller"] if t.target in CONTROLLER_TARGETS else ["agent", "controller"]
    fix = "pass tune.preset_dir=DIR with a folder you can write"
    for g in groups:
        folder, f = root / g, root / g / f"{t.preset}.yaml"
        try:
            check_writable(str(folder), "tune.preset_dir")
        except ConfigError:
            raise ConfigError(f"the preset {f} could not be written after the trials: {folder} is not writable; "
                              f"{fix}") from None
        if f.exists() and not (f.is_file() and os.access(f, os.W_OK)):
            raise ConfigError(f"the preset {f} exists and is not a writable file; {fix}, or tune.preset=NEW")


def _check_seed(cfg: DictConfig) -> None:
    """The tuning seed must share no run with the evaluation seed, training's validation seed or its streams."""
    from fipwc_cli.streams import TRAIN_STREAM_BASE  # not train.vecenv: that imports SB3 and torch (seconds)

    s = cfg.tune.seed
    if not (isinstance(s, int) and not isinstance(s, bool) and s >= 0):
        raise ConfigError(f"tune.seed must be a non-negative integer, got {s!r}; pass e.g. --seed 1000")
    taken = {EVALUATION_SEED: "the evaluation seed of fipwc mc and compare",
             int(cfg.train.eval_seed): "training's validation seed (train.eval_seed)"}
    if s in taken:
        raise ConfigError(f"tune.seed={s} is {taken[s]}; tune on a disjoint seed, e.g. --seed 1000")
    if s >= TRAIN_STREAM_BASE:
        raise ConfigError(f"tune.seed={s} may be a training stream (seeds >= {TRAIN_STREAM_BASE:,}); "
                          f"pass e.g. --seed 1000")


def preset_root(cfg: DictConfig):
    """The conf/ folder the preset is written to: ``tune.preset_dir``, by default ``<out_dir>/conf``, which
    every command run with the same ``--out`` adds to Hydra's search path (:func:`fipwc_cli.composition.user_conf`)."""
    from pathlib import Path

    d = cfg.tune.get("preset_dir")
    return Path(str(d)) if d else Path(str(cfg.get("out_dir") or "outputs")) / "conf"
