"""``fipwc mc`` and ``fipwc evaluate``: one Monte Carlo study (run, continued or reused), then its summary."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig

from fipwc_cli.logs import info
from fipwc_cli.montecarlo import prepare, run_study, spec_from_cfg
from fipwc_cli.results import store
from fipwc_cli.results.atomic import write_pointer


def mc(cfg: DictConfig, hydra_dir: Path | None) -> Path:
    """Run the study ``cfg`` describes, point ``hydra_dir`` at it, print and log its summary."""
    from fipwc_cli.controllers.policy import normalization_note

    note = normalization_note(cfg.controller)
    if note:  # the policy sees normalised observations, not the env's: say so before the run
        info(note)
    spec = spec_from_cfg(cfg)
    before = _results_stamp(spec.directory)
    d = run_study(cfg, resume_hint="rerun the same command with --resume", spec=spec)
    if hydra_dir is not None:
        # A pointer from the Hydra job folder to its study, so `compare --from` can gather a multirun.
        write_pointer(hydra_dir / "study_dir.txt", d)
    if not (d / store.RESULTS).is_file():  # a shard whose study other shards have yet to finish (it said so)
        info(f"Shard {cfg.mc.shard} of {cfg.mc.shards} written to {d}; the study is not complete yet")
        return d
    print_summary(d)
    # A reused study was not written: say so rather than claim a write (its own line said "Reusing ...").
    info(f"Study written to {d}" if _results_stamp(d) != before else f"Study folder (stored, not rewritten): {d}")
    return d


def _results_stamp(d: Path) -> tuple[int, int] | None:
    """``results.parquet``'s (inode, mtime) in folder ``d``, None without one: a rewrite changes it."""
    try:
        st = (d / "results.parquet").stat()
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns


def summary_line(s: dict) -> str:
    """The summary of ``_summary.json`` in one line (for logs and ``fipwc studies``)."""
    r = s["reward"]
    return (f"{s['study']}: {s['controller']} / {s['scenario']}, {r['runs']} runs, seed {s['seed']}: mean "
            f"{r['mean']:,.2f}, std {r['std']:,.2f}, median {r['median']:,.2f}, P5 {r['p05']:,.2f}, "
            f"P95 {r['p95']:,.2f}, diverged {r['diverged']}, 95% CI of mean [{r['ci95_low']:,.2f}, "
            f"{r['ci95_high']:,.2f}]")


def print_summary(d: Path) -> None:
    """The study's summary as a rich table on the console, and as one line in the log file."""
    from rich.console import Console
    from rich.table import Table

    s = json.loads((d / store.SUMMARY_JSON).read_text())
    r = s["reward"]
    t = Table(title=f"{s['controller']} / {s['scenario']}  ({r['runs']} runs, seed {s['seed']})")
    for col in ("mean", "std", "median", "p05", "p95", "diverged", "95% CI of mean"):
        t.add_column(col, justify="right")
    t.add_row(f"{r['mean']:,.2f}", f"{r['std']:,.2f}", f"{r['median']:,.2f}", f"{r['p05']:,.2f}",
              f"{r['p95']:,.2f}", str(r["diverged"]), f"[{r['ci95_low']:,.1f}, {r['ci95_high']:,.1f}]")
    Console(width=max(Console().width, 110)).print(t)
    info(summary_line(s), file_only=True)


def check(cfg: DictConfig) -> None:
    """Runs, chunking, workers and seed are valid, the studies folder can be written, the controller builds (and
    is kept for this process's run of the same config: it is built once, :func:`fipwc_cli.montecarlo.prepare`)."""
    from fipwc_cli.config import check_mc
    from fipwc_cli.paths import check_writable

    check_mc(cfg)
    check_writable(str(cfg.mc.studies_dir), "mc.studies_dir")
    prepare(cfg)


run = mc
