"""``fipwc studies``: the stored MC studies as a table, and ``fipwc studies show ID``: one study's summary.

Reads only the studies folder (``_identity.json``, ``_summary.json``, ``_manifest.json``); no Hydra run folder is
made. A damaged file is named in one line (the listing marks that study and lists the others); ``show`` prints a
summary only if it and results.parquet match the study's manifest.
"""

from __future__ import annotations

import json
from pathlib import Path

from fipwc_cli.results import manifest, store
from fipwc_cli.results.catalog import find_study, list_studies
from fipwc_cli.results.shard_manifest import progress


def _unfinished(d: Path) -> str:
    """``unfinished`` with what its manifests list as done, e.g. ``unfinished: 700/2,000 runs, 2 shards running``."""
    done, runs, running = progress(d)
    if not runs:
        return "unfinished"
    tail = f", {len(running)} shard(s) running" if running else ""
    return f"unfinished: {done:,}/{runs:,} runs{tail}"


def list_command(studies_dir: Path) -> int:
    """Print every stored study (newest first) and return how many there are."""
    from rich.console import Console
    from rich.table import Table

    found = list_studies(studies_dir)
    console = Console(width=max(Console().width, 130))
    if not found:
        console.print(f"No studies in {studies_dir} (run `fipwc mc` or `fipwc compare` first, or pass "
                      f"--studies-dir DIR)", markup=False, highlight=False)
        return 0
    t = Table(title=f"Studies in {studies_dir}")
    for col, just in (("id", "left"), ("controller", "left"), ("scenario", "left"), ("runs", "right"),
                      ("mean reward", "right"), ("date", "left")):
        t.add_column(col, justify=just, overflow="fold")
    for s in found:
        mean = "damaged" if s.problem else f"{s.mean:,.2f}" if s.mean is not None else _unfinished(s.directory)
        t.add_row(s.study, s.controller or "?", s.scenario or "?", f"{s.runs:,}" if s.runs else "?", mean,
                  s.date.strftime("%Y-%m-%d %H:%M"))
    console.print(t)
    for s in found:
        if s.problem:
            console.print(f"Damaged: {s.problem}", markup=False, highlight=False)
    console.print("`fipwc studies show ID` prints one summary (a unique prefix of the id is enough).",
                  markup=False, highlight=False)
    return len(found)


def show_command(studies_dir: Path, sid: str) -> Path:
    """Print the summary of study ``sid`` (or say it is unfinished); raises StudyError if there is none."""
    from fipwc_cli.commands.mc import print_summary

    s = find_study(studies_dir, sid)
    if s.problem:
        raise store.StudyError(s.problem)
    if not s.complete:
        parts = len(store.part_files(s.directory))
        _done, _runs, running = progress(s.directory)
        todo = (f"shards running: {', '.join(running[:4])}; the last one to finish assembles it" if running else
                "rerun its `fipwc mc` command with --resume")
        raise store.StudyError(f"study {s.study} is {_unfinished(s.directory)} ({parts} chunk(s) stored, no "
                               f"results.parquet); {todo}")
    verify(s.directory)
    print_summary(s.directory)
    summ = json.loads((s.directory / store.SUMMARY_JSON).read_text())
    print(f"open-loop-unstable draws: {summ['open_loop_unstable_runs']}, mean saturation share: "
          f"{summ['mean_saturated_frac']:.3f}, mean RMS force: {summ['mean_rms_force']:.3f} N")
    print(f"Folder: {s.directory} (results.parquet, _summary.md, _config.yaml)")
    return s.directory


def verify(d: Path) -> None:
    """results.parquet and the summaries match the study's manifest; else a one-line StudyError naming the file."""
    m = manifest.load(d)
    if m is None:
        raise store.StudyError(f"study {d} has no {manifest.MANIFEST} (written by an older fipwc, or damaged), so "
                               f"its summary cannot be verified; rerun its `fipwc mc` command with --rerun")
    for name, sha in ((store.RESULTS, (m.get("results") or {}).get("sha256")),
                      (store.SUMMARY_JSON, m["files"].get(store.SUMMARY_JSON))):
        why = manifest.mismatch(d / name, sha)
        if why:
            raise store.StudyError(f"{d / name}: {why}; rerun the study's `fipwc mc` command (it rebuilds the "
                                   f"study from its verified parts)")
