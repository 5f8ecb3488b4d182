"""Up-front checks of a command line, before Hydra creates any output folder.

Every combination of a multirun sweep is composed and checked, so a typo in the fifth value of a sweep
fails before the first job starts. Each command's own checks are its module's ``check``
(:mod:`fipwc_cli.commands`).
"""

from __future__ import annotations

# Composition lives one layer down (the commands compose too); re-exported for callers of validate.compose.
from fipwc_cli.composition import MAX_SWEEP_CHECKS, compose, expand  # noqa: F401
from fipwc_cli.paths import check_writable

LAUNCHER_PLUGINS = {  # hydra/launcher choice → (its Hydra plugin under hydra_plugins/, the extra that installs it)
    "joblib": ("hydra_joblib_launcher", "cluster"),
    **{k: ("hydra_submitit_launcher", "cluster") for k in ("submitit_local", "submitit_slurm", "slurm")},
    **{k: ("hydra_ray_launcher", "ray") for k in ("ray", "ray_local")},
}


def check_launcher(overrides: list[str]) -> None:
    """A ``hydra/launcher=NAME`` whose Hydra plugin is not installed is one line naming the extra to install
    (Hydra's own error is a page, after its output folder is made)."""
    import importlib.util

    from fipwc_cli.errors import ConfigError

    for ov in overrides:
        k, eq, v = ov.partition("=")
        name = v.strip()
        if not eq or k.lstrip("+") != "hydra/launcher" or name not in LAUNCHER_PLUGINS:
            continue
        mod, extra = LAUNCHER_PLUGINS[name]
        try:
            found = importlib.util.find_spec(f"hydra_plugins.{mod}") is not None
        except ModuleNotFoundError:  # no Hydra plugin at all
            found = False
        if not found:
            raise ConfigError(f"hydra/launcher={name} needs Hydra's {mod.replace('_', '-')} plugin, which is not "
                              f"installed: pip install -e \".[{extra}]\" (docs/cluster.md)")


def check_hydra_dirs(overrides: list[str], multirun: bool) -> None:
    """An explicit ``hydra.run.dir=...`` (``hydra.sweep.dir`` for -m) must be writable too; Hydra creates
    it before any fipwc code runs, so a bad one would otherwise fail with a traceback."""
    key = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    for ov in overrides:
        k, _, v = ov.lstrip("+").partition("=")
        if k == key and v:
            # Only the part before any ${...} interpolation is known here; checking it is still right.
            check_writable(v.split("${", 1)[0].strip("'\"") or ".", key)


def check_config(command: str, cfg) -> None:
    """The command's checks on one composed config (:func:`fipwc_cli.commands.dispatch.check`)."""
    from fipwc_cli.commands.dispatch import check

    check(command, cfg)


def validate_overrides(command: str, overrides: list[str], multirun: bool) -> None:
    """Compose and check every job of the command line; the first problem raises a one-line error."""
    check_hydra_dirs(overrides, multirun)
    check_launcher(overrides)
    for ovs in expand(overrides, multirun):
        check_config(command, compose(ovs))
