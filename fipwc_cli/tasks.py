"""The Hydra task: one entry point that every ``fipwc`` command runs under Hydra.

The command is carried in ``hydra.job.name`` (so it survives launchers that run
jobs in other processes) and is looked up in :data:`fipwc_cli.commands.dispatch.COMMANDS`.
"""

from __future__ import annotations

import sys

from omegaconf import DictConfig


def output_dir():
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def run_command(cfg: DictConfig, command: str) -> object:
    """Run one command on a composed config (no Hydra needed; the tests call this directly)."""
    from fipwc_cli.commands.dispatch import run

    return run(command, cfg, output_dir())


def hydra_task(cfg: DictConfig) -> object:
    """The function decorated by ``hydra.main`` in :mod:`fipwc_cli.cli`."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from fipwc_cli.errors import FipwcError, Interrupted
    from fipwc_cli.threads import configure_threads

    hc = HydraConfig.get()
    command = hc.job.name
    launcher = OmegaConf.to_container(hc.launcher, resolve=True) if "launcher" in hc else None
    configure_threads(cfg, launcher if hc.mode.name == "MULTIRUN" else None)
    try:
        return run_command(cfg, command)
    except Interrupted as e:  # a stop asked for (SIGINT, SIGTERM): what was done is kept; not an error
        print(f"Stopped: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    except FipwcError as e:
        print(f"Error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print("Stopped: interrupted; finished chunks and checkpoints are kept, rerun with --resume", file=sys.stderr)
        raise SystemExit(130) from None
    except OSError as e:
        import os

        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        import errno

        where = f" {e.filename}" if getattr(e, "filename", None) else ""
        # Only a full disk or quota calls for freeing space; other errors (permissions, same file, ...) do not.
        hint = "free some space or choose" if e.errno in (errno.ENOSPC, errno.EDQUOT) else "choose"
        print(f"Error: could not write{where}: {e.strerror or e}; {hint} another output "
              f"folder with --out DIR (or out_dir=DIR)", file=sys.stderr)
        raise SystemExit(2) from None
