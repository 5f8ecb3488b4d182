"""The commands run under Hydra, by name: each module's ``check(cfg)`` refuses bad input in one line and its
``run(cfg, out)`` runs it. :func:`fipwc_cli.validate.validate_overrides` composes every job and calls
:func:`check` before Hydra creates a folder; :func:`fipwc_cli.tasks.run_command` calls :func:`run` under
Hydra. Adding a command is one module in this package (``check`` and ``run``), one entry in :data:`COMMANDS`
and one Typer function in ``cli.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from omegaconf import DictConfig

from fipwc_cli.commands import compare, mc, simulate, train, tune
from fipwc_cli.paths import check_writable


@dataclass(frozen=True)
class Command:
    """One command: ``module.check(cfg)`` refuses bad input in one line; ``module.run(cfg, out)`` runs it."""

    name: str
    module: ModuleType


COMMANDS: dict[str, Command] = {c.name: c for c in (
    Command("mc", mc), Command("evaluate", mc), Command("simulate", simulate), Command("compare", compare),
    Command("train", train), Command("tune", tune),
)}


def _command(name: str) -> Command:
    if name not in COMMANDS:
        raise ValueError(f"unknown command {name!r}; choose one of {sorted(COMMANDS)}")
    return COMMANDS[name]


def check(name: str, cfg: DictConfig) -> None:
    """The checks every command shares (the scenario builds; ``out_dir`` is writable), then its own."""
    from fipwc_cli.builders import scenario_from_cfg
    from fipwc_cli.limits import check_limits

    threads = cfg.get("threads")
    if threads is not None and not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 0):
        from fipwc_cli.errors import ConfigError

        raise ConfigError(f"threads must be null (auto), 0 (auto) or a positive integer, got {threads!r}; "
                          f"pass e.g. threads=1")
    check_limits(cfg)  # seeds, run indices and array sizes, before anything is built
    scenario_from_cfg(cfg)
    check_writable(str(cfg.out_dir), "out_dir")  # Hydra's run folder goes under it (conf/config.yaml)
    _command(name).module.check(cfg)


def run(name: str, cfg: DictConfig, out: Path | None) -> object:
    """Run command ``name`` on a composed config; ``out`` is Hydra's run folder (None outside Hydra)."""
    return _command(name).module.run(cfg, out)
