"""Up-front checks of a command's config, before Hydra creates any output folder.

Every combination of a multirun sweep is composed and checked, so a typo in
the fifth value of a sweep fails before the first job starts.
"""

from __future__ import annotations

from omegaconf import DictConfig

# Composition lives one layer down (the commands compose too); re-exported for callers of validate.compose.
from fipwc_cli.composition import MAX_SWEEP_CHECKS, compose, expand  # noqa: F401

MIN_FREE_BYTES = 50 * 2**20


def _can_create_file_in(folder) -> bool:
    """Whether a file can really be created in ``folder``: ``os.access`` says yes to root on a read-only
    file system's folders, so try it (an anonymous temporary, gone when closed: nothing is left behind)."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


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
    fix = f"pass --out DIR (or {key}=DIR) with a folder you can write"
    if not anc.is_dir():
        raise ConfigError(f"{key}={path!r} cannot be created: {anc} is a file, not a folder; {fix}")
    if not os.access(anc, os.W_OK | os.X_OK) or not _can_create_file_in(anc):
        where = "" if anc == p else f" (its nearest existing folder {anc} is not)"
        raise ConfigError(f"{key}={path!r} is not writable{where}: nothing was written; {fix}")
    free = shutil.disk_usage(anc).free
    if free < MIN_FREE_BYTES:
        raise ConfigError(f"{key}={path!r}: only {free / 2**20:.1f} MiB free on its disk; free some space "
                          f"or choose another folder with --out DIR")


def check_hydra_dirs(overrides: list[str], multirun: bool) -> None:
    """An explicit ``hydra.run.dir=...`` (``hydra.sweep.dir`` for -m) must be writable too; Hydra creates
    it before any fipwc code runs, so a bad one would otherwise fail with a traceback."""
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    for ov in overrides:
        k, _, v = ov.lstrip("+").partition("=")
        if k == key and v:
            # Only the part before any ${...} interpolation is known here; checking it is still right.
            check_writable(v.split("${", 1)[0].strip("'\"") or ".", key)


def check_config(command: str, cfg: DictConfig) -> None:
    """Domain checks that the schemas cannot express (signs, NaN, controller keys, files)."""
    from fipwc_cli import config as C

    sc_parts = (C.build_plant(cfg), C.build_disturbance(cfg), C.build_uncertainty(cfg), C.build_sim(cfg),
                C.build_reward(cfg))
    check_writable(str(cfg.out_dir), "out_dir")  # Hydra's run folder goes under it (conf/config.yaml)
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
        from fipwc_cli.commands.compare import check_compare_config, study_overrides

        check_compare_config(cfg)
        if cfg.compare.from_dir is None:
            for ovs in study_overrides(cfg, []):  # every study of the comparison, as `fipwc mc` would check it
                check_config("mc", compose(ovs))


def validate_overrides(command: str, overrides: list[str], multirun: bool) -> None:
    """Compose and check every job of the command line; the first problem raises a one-line error."""
    check_hydra_dirs(overrides, multirun)
    for ovs in expand(overrides, multirun):
        check_config(command, compose(ovs))
