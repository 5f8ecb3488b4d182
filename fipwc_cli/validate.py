"""Up-front checks of a command line, before Hydra creates any output folder.

Every combination of a multirun sweep is composed and checked, so a typo in the fifth value of a sweep
fails before the first job starts. Each command's own checks are its module's ``check``
(:mod:`fipwc_cli.commands`).
"""

from __future__ import annotations

# Composition lives one layer down (the commands compose too); re-exported for callers of validate.compose.
from fipwc_cli.composition import MAX_SWEEP_CHECKS, compose, expand  # noqa: F401
from fipwc_cli.paths import check_writable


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
    """The command's checks on one composed config (:func:`fipwc_cli.commands.check`)."""
    from fipwc_cli.commands import check

    check(command, cfg)


def validate_overrides(command: str, overrides: list[str], multirun: bool) -> None:
    """Compose and check every job of the command line; the first problem raises a one-line error."""
    check_hydra_dirs(overrides, multirun)
    for ovs in expand(overrides, multirun):
        check_config(command, compose(ovs))
