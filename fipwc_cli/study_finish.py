"""A study's completion: its verified parts gathered into ``results.parquet``, and its summaries.

Whoever completes a study (its one-process run, its driver, or the shard that finds every part present,
:mod:`fipwc_cli.study_shards`) goes through :func:`complete`: runs 0..N-1 exactly once, every part's SHA-256
matching the manifest, the summaries written before the results, and the manifest naming all of them last.

``_summary.json`` also records the study's compute time (``compute``): the CPU seconds of every part summed over
the processes and machines that computed them (``cpu_s``, its parts that recorded one, of how many), and the mean
per run. It is a measurement of the run, not a number of the study, so two runs of one study differ in it only.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from fipwc_cli.errors import StudyError
from fipwc_cli.logs import info
from fipwc_cli.results import manifest, resume, store
from fipwc_cli.results.identity import StudySpec
from fipwc_cli.results.resume import n_chunks
from fipwc_cli.results.summary import study_summary, summary_markdown


def compute_time(m: dict) -> dict:
    """The CPU seconds recorded in the manifest's parts: summed, per run, and how many parts recorded one."""
    timed = [e for e in m["parts"].values() if isinstance(e.get("cpu_s"), (int, float))]
    cpu = float(sum(e["cpu_s"] for e in timed))
    runs = sum(e["rows"] for e in timed)
    return {"cpu_s": round(cpu, 3), "cpu_s_per_run": round(cpu / runs, 6) if runs else None,
            "parts_timed": len(timed), "parts": len(m["parts"])}


def _summary_problem(d: Path, m: dict, resamples: int) -> str | None:
    """Why the stored summary must be recomputed (None if it matches the manifest and ``mc.bootstrap``)."""
    for name in (store.SUMMARY_JSON, store.SUMMARY_MD):
        why = manifest.mismatch(d / name, m["files"].get(name))
        if why:
            return why
    try:
        summ = store.read_json(d / store.SUMMARY_JSON)
    except StudyError as e:
        return str(e)
    if summ.get("study") != d.name:  # its checksum matched a forged manifest
        return f"it is the summary of study {summ.get('study')}"
    had = summ.get("bootstrap_resamples")
    return None if had == resamples else f"it was made with mc.bootstrap={had or 'an unrecorded count'}"


def write_summary(d: Path, m: dict, df: pd.DataFrame, resamples: int) -> None:
    summ = {**study_summary(df, resamples), "compute": compute_time(m)}
    store.write_json(d / store.SUMMARY_JSON, summ)
    store.write_text(d / store.SUMMARY_MD, summary_markdown(summ))
    manifest.record_file(d, m, store.SUMMARY_JSON)
    manifest.record_file(d, m, store.SUMMARY_MD)


def refresh_summary(d: Path, m: dict, resamples: int) -> None:
    """Recompute a reused study's summary from its (verified) results when it was made with another
    ``mc.bootstrap`` (the resample count changes only the CI, so it is not part of the identity), or when it
    does not match the manifest (damaged)."""
    why = _summary_problem(d, m, resamples)
    if why is None:
        return
    write_summary(d, m, store.read_results(d), resamples)
    manifest.save(d, m)
    info(f"  its summary was recomputed with mc.bootstrap={resamples} ({why})")


def complete(spec: StudySpec, m: dict, resamples: int) -> None:
    """Gather the verified parts into results.parquet (runs 0..N-1, each exactly once), with the summaries."""
    d = spec.directory
    frames = [resume.read_verified_part(d, c, spec, m) for c in range(n_chunks(spec.runs, m["chunk_size"]))]
    df = pd.concat(frames, ignore_index=True)
    store.check_rows(df, d / store.RESULTS, spec.study, 0, spec.runs)  # runs 0..N-1, each exactly once
    # Summaries first, results, then the manifest naming them: a study is complete once all three match.
    write_summary(d, m, df, resamples)
    store.write_table(d / store.RESULTS, df, resume.part_meta(spec, df["run"].to_numpy()))
    m["results"] = manifest.entry(d / store.RESULTS, len(df))
    manifest.save(d, m)
