"""Composing a job's config with Hydra's compose API, and turning Hydra's composition errors into one line.

This sits below the command layer: the up-front checks (:mod:`fipwc_cli.validate`), the commands
(``compare`` composes one config per study) and the tests compose through it. It imports no command code.
"""

from __future__ import annotations

import difflib
import itertools

from omegaconf import DictConfig, OmegaConf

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


def user_conf(overrides: list[str]):
    """``<out_dir>/conf`` (``fipwc tune``'s presets, :func:`fipwc_cli.tune.check.preset_root`) when that folder
    exists, else None. ``out_dir`` is the last plain ``out_dir=`` override (``--out``), else ``outputs``."""
    from pathlib import Path

    out = "outputs"
    for ov in overrides:
        key, eq, value = ov.partition("=")
        if eq and key.lstrip("+") == "out_dir" and "," not in value:
            out = value.strip().strip("'\"")
    d = Path(out) / "conf"
    return d.resolve() if d.is_dir() else None


def searchpath_overrides(overrides: list[str]) -> list[str]:
    """``hydra.searchpath=[file://<out_dir>/conf]`` when that folder exists (and the overrides set no search
    path themselves): a tuned preset there is found by ``controller=<preset>`` or ``agent=<preset>``. Hydra
    searches it after the package's conf/, so a shipped name always means the shipped preset."""
    d = user_conf(overrides)
    if d is None or any(o.lstrip("+").startswith("hydra.searchpath") for o in overrides):
        return []
    return [f"hydra.searchpath=['file://{d}']"]


SUBMITIT_LAUNCHERS = {"submitit_local": "local", "submitit_slurm": "slurm", "slurm": "slurm"}
RAY_LAUNCHERS = ("ray_local", "ray")  # fipwc's preset (conf/hydra/launcher/ray_local.yaml) and the plugin's own


def launcher_overrides(overrides: list[str], multirun: bool, cores: int | None = None) -> list[str]:
    """``hydra.launcher.cpus_per_task=N`` for the submitit launchers (the Ray launchers: :func:`_ray_cpus`)
    when the command line sets none: a job's
    ``threads=N`` when given; else, on ``submitit_local`` (every job of the sweep a subprocess of this machine,
    up to ``array_parallelism`` at once) ``cores // parallel jobs``, and on ``submitit_slurm`` 1 (SLURM's own
    default: a job must not size its pools by the node's cores). The ``slurm`` preset keeps its
    ``cpus_per_task: 4`` unless ``threads`` is given. Each job then sets its thread counts from it
    (:func:`fipwc_cli.threads.auto_threads`)."""
    import os

    def last(key: str) -> str | None:
        v = None
        for o in overrides:
            k, eq, val = o.partition("=")
            if eq and k.lstrip("+") == key:
                v = val.strip()
        return v

    if last("hydra/launcher") in RAY_LAUNCHERS:
        return _ray_cpus(overrides, multirun, last, cores)
    kind = SUBMITIT_LAUNCHERS.get(last("hydra/launcher") or "")
    if not multirun or kind is None or last("hydra.launcher.cpus_per_task") is not None:
        return []
    threads = last("threads")
    if threads is not None and threads.isdigit() and int(threads) > 0:
        return [f"hydra.launcher.cpus_per_task={int(threads)}"]
    if last("hydra/launcher") == "slurm":
        return []
    if kind == "slurm":
        return ["hydra.launcher.cpus_per_task=1"]
    par = last("hydra.launcher.array_parallelism")
    jobs = len(expand(overrides, multirun))
    if par is not None and par.isdigit() and int(par) > 0:
        jobs = min(jobs, int(par))
    cores = cores or os.cpu_count() or 1
    return [f"hydra.launcher.cpus_per_task={max(1, cores // max(1, jobs))}"]


def _ray_cpus(overrides: list[str], multirun: bool, last, cores: int | None) -> list[str]:
    """``ray.remote.num_cpus`` per job for the Ray launchers (``hydra/launcher=ray_local`` or ``ray``) when the
    command line sets none: ``threads=N`` when given; else, on a local instance (no ``ray.init.address``),
    ``cores // jobs`` with cores ``ray.init.num_cpus`` or this machine's; on a cluster 1."""
    import os

    if not multirun or last("hydra.launcher.ray.remote.num_cpus") is not None:
        return []
    key = "++hydra.launcher.ray.remote.num_cpus"  # the plugin's own `ray` has no such key yet
    threads = last("threads")
    if threads is not None and threads.isdigit() and int(threads) > 0:
        return [f"{key}={int(threads)}"]
    if last("hydra.launcher.ray.init.address") not in (None, "null"):
        return [f"{key}=1"]
    n = last("hydra.launcher.ray.init.num_cpus")
    cores = int(n) if n is not None and n.isdigit() and int(n) > 0 else cores or os.cpu_count() or 1
    return [f"{key}={max(1, cores // max(1, len(expand(overrides, multirun))))}"]


def compose(overrides: list[str]) -> DictConfig:
    """Compose the config for one job with Hydra's compose API (no output folder, no logging)."""
    from hydra import compose as hcompose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from fipwc_cli.config import register_configs
    from fipwc_cli.errors import ConfigError
    from fipwc_cli.paths import conf_dir

    check_added_keys(overrides)
    register_configs()
    GlobalHydra.instance().clear()
    overrides = [*overrides, *searchpath_overrides(overrides)]
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        try:
            return hcompose(config_name="config", overrides=overrides)
        except Exception as e:
            msg = _explain(e, overrides, lambda ovs: hcompose(config_name="config", overrides=ovs))
            if msg is None:
                raise
            raise ConfigError(msg) from e


def _schema_node(path: list[str]):
    """The schema node at ``path`` in :class:`fipwc_cli.config.Config`, or None where the schema is open
    (``controller`` is checked per kind by the controller builder; ``agent.es``/``agent.extra`` are free)."""
    from fipwc_cli.config import Config

    node = OmegaConf.structured(Config)
    for part in path:
        if not OmegaConf.is_dict(node) or part not in node:
            return None
        node = node._get_node(part)
    return node


def check_added_keys(overrides: list[str]) -> None:
    """Refuse ``+key=value`` / ``++key=value`` for a key the schema does not have.

    Hydra's ``+`` adds a key even to a structured config, so ``+mc.rnus=100`` or ``+bogus=1`` would be
    accepted and silently ignored. Keys under an open node (``controller``, ``agent.es``, ``agent.extra``)
    and group choices (``+hydra/launcher=...``) are left to their own checks.
    """
    from fipwc_cli.errors import ConfigError

    for ov in overrides:
        if not ov.startswith("+"):
            continue
        key = ov.lstrip("+").split("=", 1)[0]
        if "/" in key or key.split(".")[0] == "hydra" or "=" not in ov:
            continue
        parts = key.split(".")
        parent = _schema_node(parts[:-1]) if len(parts) > 1 else _schema_node([])
        if parent is None or not OmegaConf.is_dict(parent):
            continue
        if OmegaConf.get_type(parent) in (dict, None) or parts[-1] in parent:
            continue  # an open dict, or a key the schema has (Hydra then adds or overrides it as usual)
        keys = [str(k) for k in parent]
        where = ".".join(parts[:-1])
        close = difflib.get_close_matches(parts[-1], keys, n=1)
        hint = f"did you mean {(where + '.' if where else '') + close[0]!r}?" if close else "check its spelling:"
        raise ConfigError(f"unknown config key {key!r} in {ov!r}; {hint} {where or 'the config'} has keys "
                          f"{', '.join(keys)}")


_EXPECTED = (("to Float", "a number"), ("to Integer", "an integer"), ("valid bool", "true or false"),
             ("ListConfig", "a list"))


def _explain(e: Exception, overrides: list[str], compose_fn) -> str | None:
    """One line naming the fix for Hydra's commonest composition errors (unknown preset, unknown key, a value
    of the wrong type); None keeps Hydra's own message. ``compose_fn`` composes the config without the bad
    override, for the keys and values the message suggests."""
    from hydra.errors import ConfigCompositionException, MissingConfigException

    def base_without(ov: str):
        try:
            return compose_fn([o for o in overrides if o != ov])
        except Exception:
            return None

    text = str(e)
    if isinstance(e, MissingConfigException) and e.options and "/" in (e.missing_cfg_file or ""):
        group, name = e.missing_cfg_file.rsplit("/", 1)
        # The ConfigStore's schemas (<name>_schema) sit in the group too, but are not presets to choose.
        options = [o for o in e.options if not o.endswith("_schema")]
        return f"unknown {group} preset {name!r} ({group}={name}); choose one of {', '.join(options)}"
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
        elif OmegaConf.is_dict(example):  # the node is a mapping, whatever the value's type said
            expected = "a mapping {key:value,...}"
            example = "{" + ",".join(f"{k}:{v}" for k, v in example.items()) + "}"
        eg = f"; pass e.g. {key}={example}" if example is not None else f"; pass {expected}"
        return f"{key} must be {expected}, got {value!r}{eg}"
    return None
