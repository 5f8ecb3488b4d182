"""Up-front checks of a command's config, before Hydra creates any output folder.

Every combination of a multirun sweep is composed and checked, so a typo in
the fifth value of a sweep fails before the first job starts.
"""

from __future__ import annotations

import itertools

from omegaconf import DictConfig

MAX_SWEEP_CHECKS = 256


def expand(overrides: list[str], multirun: bool) -> list[list[str]]:
    """The override lists of each job (one list when not a multirun). ``hydra.*`` keys are dropped."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(overrides)
    lists = []
    for o in parsed:
        key = o.get_key_element()
        if key.split("/")[0].split(".")[0].lstrip("+~") == "hydra":
            continue
        if multirun and o.is_sweep_override():
            lists.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            lists.append([o.input_line])
    combos = [list(c) for c in itertools.product(*lists)]
    return combos[:MAX_SWEEP_CHECKS]


def compose(overrides: list[str]) -> DictConfig:
    """Compose the config for one job with Hydra's compose API (no output folder, no logging)."""
    from hydra import compose as hcompose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from fipwc_cli.cli import CONF_DIR
    from fipwc_cli.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        try:
            return hcompose(config_name="config", overrides=overrides)
        except Exception as e:
            msg = _explain(e, overrides, lambda ovs: hcompose(config_name="config", overrides=ovs))
            if msg is None:
                raise
            from fipwc_cli.config import ConfigError

            raise ConfigError(msg) from e


_EXPECTED = (("to Float", "a number"), ("to Integer", "an integer"), ("valid bool", "true or false"),
             ("ListConfig", "a list"))


def _explain(e: Exception, overrides: list[str], compose_fn) -> str | None:
    """One line naming the fix for Hydra's commonest composition errors (unknown preset, unknown key, a value
    of the wrong type); None keeps Hydra's own message. ``compose_fn`` composes the config without the bad
    override, for the keys and values the message suggests."""
    from hydra.errors import ConfigCompositionException, MissingConfigException
    from omegaconf import OmegaConf

    def base_without(ov: str):
        try:
            return compose_fn([o for o in overrides if o != ov])
        except Exception:
            return None

    text = str(e)
    if isinstance(e, MissingConfigException) and e.options and "/" in (e.missing_cfg_file or ""):
        group, name = e.missing_cfg_file.rsplit("/", 1)
        return f"unknown {group} preset {name!r} ({group}={name}); choose one of {', '.join(e.options)}"
    if not isinstance(e, ConfigCompositionException):
        return None
    if text.startswith("Could not override '"):
        key = text.split("'")[1]
        ov = next((o for o in overrides if o.lstrip("+~").split("=")[0] == key), key)
        parent, _, leaf = key.rpartition(".")
        base = base_without(ov)
        node = (OmegaConf.select(base, parent) if parent else base) if base is not None else None
        if not OmegaConf.is_dict(node):
            return f"unknown config key {key!r}; check its spelling"
        keys = [str(k) for k in node]
        import difflib

        close = difflib.get_close_matches(leaf, keys, n=1)
        hint = f"did you mean {(parent + '.' if parent else '') + close[0]!r}?" if close else "check its spelling:"
        return f"unknown config key {key!r}; {hint} {parent or 'the config'} has keys {', '.join(keys)}"
    if text.startswith("Error merging override ") and e.__cause__ is not None:
        ov = text[len("Error merging override "):]
        key, _, value = ov.lstrip("+~").partition("=")
        cause = str(e.__cause__).splitlines()[0]
        expected = next((want for sign, want in _EXPECTED if sign in cause), None)
        if expected is None:
            return None
        base = base_without(ov)
        example = OmegaConf.select(base, key) if base is not None else None
        if isinstance(example, bool):
            example = str(example).lower()
        elif OmegaConf.is_list(example):
            example = "[" + ",".join(str(v) for v in example) + "]"
        eg = f"; pass e.g. {key}={example}" if example is not None else f"; pass {expected}"
        return f"{key} must be {expected}, got {value!r}{eg}"
    return None


MIN_FREE_BYTES = 50 * 2**20


def check_writable(path: str, key: str) -> None:
    """The folder ``path`` (config key ``key``) can be created and written, with some free space."""
    import os
    import shutil
    from pathlib import Path

    from fipwc_cli.config import ConfigError

    p = Path(path).absolute()
    anc = p
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise ConfigError(f"{key}={path!r} cannot be created: {anc} is a file, not a folder; choose another {key}")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}={path!r} is not writable ({anc}); choose a folder you can write, e.g. "
                          f"{key}=outputs/...")
    free = shutil.disk_usage(anc).free
    if free < MIN_FREE_BYTES:
        raise ConfigError(f"{key}={path!r}: only {free / 2**20:.1f} MiB free on its disk; free some space "
                          f"or choose another {key}")


def check_config(command: str, cfg: DictConfig) -> None:
    """Domain checks that the schemas cannot express (signs, NaN, controller keys, files)."""
    from fipwc_cli import config as C

    sc_parts = (C.build_plant(cfg), C.build_disturbance(cfg), C.build_uncertainty(cfg), C.build_sim(cfg),
                C.build_reward(cfg))
    if command in ("mc", "evaluate"):
        C.check_mc(cfg)
    if command in ("mc", "evaluate", "compare"):
        check_writable(str(cfg.mc.studies_dir), "mc.studies_dir")
    if command == "train":
        check_writable(str(cfg.train.out_dir), "train.out_dir")
    if command == "simulate" and cfg.simulate.run < 0:
        raise C.ConfigError(f"simulate.run must be a non-negative integer, got {cfg.simulate.run}")
    if command in ("mc", "evaluate", "simulate"):
        from omegaconf import OmegaConf

        from fipwc_cli.controllers import build

        build(OmegaConf.to_container(cfg.controller, resolve=True), sc_parts[0], sc_parts[3], sc_parts[4])
    if command == "train":
        from fipwc_cli.train.presets import check_train_config
        from fipwc_cli.train.run import check_run_folder

        check_train_config(cfg)
        check_run_folder(cfg)
    if command == "compare":
        from fipwc_cli.report.compare import check_compare_config

        check_compare_config(cfg)


def validate_overrides(command: str, overrides: list[str], multirun: bool) -> None:
    for ovs in expand(overrides, multirun):
        check_config(command, compose(ovs))
