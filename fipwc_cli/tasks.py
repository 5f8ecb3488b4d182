"""The Hydra task: one entry point that every ``fipwc`` command runs under Hydra.

The command is carried in ``hydra.job.name`` (so it survives launchers that run
jobs in other processes) and each command is one library call.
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
    if command == "mc" or command == "evaluate":
        from fipwc_cli.study import run_study

        d = run_study(cfg, resume_hint="rerun the same command with --resume")
        from fipwc_cli.results.store import atomic_write

        # A pointer from the Hydra job folder to its study, so `compare --from` can gather a multirun.
        atomic_write(output_dir() / "study_dir.txt", lambda p: p.write_text(str(d.resolve()) + "\n"))
        _print_summary(d)
        return d
    if command == "simulate":
        from fipwc_cli.simulate import simulate

        out = simulate(cfg, output_dir())
        print(f"Trajectory and figures written to {out}")
        return out
    if command == "train":
        from fipwc_cli.train.run import train

        return train(cfg, output_dir())
    if command == "compare":
        from fipwc_cli.report.compare import compare

        return compare(cfg, output_dir())
    raise ValueError(f"unknown command {command!r}")


def _print_summary(d) -> None:
    import json

    from rich.console import Console
    from rich.table import Table

    from fipwc_cli.results.store import SUMMARY_JSON

    s = json.loads((d / SUMMARY_JSON).read_text())
    r = s["reward"]
    t = Table(title=f"{s['controller']} / {s['scenario']}  ({r['runs']} runs, seed {s['seed']})")
    for col in ("mean", "std", "median", "p05", "p95", "diverged", "95% CI of mean"):
        t.add_column(col, justify="right")
    t.add_row(f"{r['mean']:,.2f}", f"{r['std']:,.2f}", f"{r['median']:,.2f}", f"{r['p05']:,.2f}",
              f"{r['p95']:,.2f}", str(r["diverged"]), f"[{r['ci95_low']:,.1f}, {r['ci95_high']:,.1f}]")
    Console(width=max(Console().width, 110)).print(t)
    print(f"Study written to {d}")


def hydra_task(cfg: DictConfig) -> object:
    """The function decorated by ``hydra.main`` in :mod:`fipwc_cli.cli`."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from fipwc_cli.errors import USER_ERRORS
    from fipwc_cli.threads import configure_threads

    hc = HydraConfig.get()
    command = hc.job.name
    launcher = OmegaConf.to_container(hc.launcher, resolve=True) if "launcher" in hc else None
    configure_threads(cfg, launcher if hc.mode.name == "MULTIRUN" else None)
    try:
        return run_command(cfg, command)
    except USER_ERRORS as e:
        print(f"Error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print("Error: interrupted; finished chunks and checkpoints are kept, rerun with --resume", file=sys.stderr)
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
              f"folder (mc.studies_dir, train.out_dir, hydra.run.dir)", file=sys.stderr)
        raise SystemExit(2) from None
