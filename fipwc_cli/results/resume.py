"""A study's parts and their manifest: writing a chunk's part, and what a reuse or a ``--resume`` may use.

One process writes a study at a time (its lock, :mod:`fipwc_cli.results.lock`). The study's ``_manifest.json``
(:mod:`fipwc_cli.results.manifest`) records each part's run range, row count and SHA-256 as it is written; a
resume uses only the parts it lists whose checksums match (any other is recomputed, saying so), continues with
the chunk size the study was started with, and the study is complete only when runs 0..N-1 appear exactly
once. A stored study is reused only if results.parquet matches the manifest and every file of the folder is
the study's own (:func:`stored_state`, :func:`fipwc_cli.results.store.study_id_problem`); else it is rebuilt.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from fipwc_cli.errors import StudyError
from fipwc_cli.logs import info
from fipwc_cli.results import manifest, store
from fipwc_cli.results.code_version import code_version
from fipwc_cli.results.identity import StudySpec


def chunk_runs(c: int, chunk: int, runs: int) -> np.ndarray:
    """The runs of chunk ``c``: ``[c·chunk, (c+1)·chunk)``, the last chunk cut at ``runs``."""
    return np.arange(c * chunk, min((c + 1) * chunk, runs))


def n_chunks(runs: int, chunk: int) -> int:
    return -(-runs // chunk)


def part_meta(spec: StudySpec, runs: np.ndarray) -> dict[bytes, bytes]:
    """The Parquet metadata of a part (or of results.parquet): the study id and the run range."""
    return {manifest.META_STUDY: spec.study.encode(), manifest.META_FIRST: str(int(runs[0])).encode(),
            manifest.META_STOP: str(int(runs[-1]) + 1).encode()}


def write_part(d: Path, c: int, runs: np.ndarray, df: pd.DataFrame, spec: StudySpec) -> dict:
    """Write chunk ``c``'s part; returns its manifest entry (run range, rows, SHA-256)."""
    path = store.part_path(d, c)
    store.write_table(path, df, part_meta(spec, runs))
    return manifest.entry(path, len(df), first=int(runs[0]), stop=int(runs[-1]) + 1, code=code_version())


def _identity_matches(d: Path, ident: dict) -> bool:
    try:
        return json.loads((d / store.IDENTITY).read_text()) == json.loads(json.dumps(ident))  # as stored (JSON types)
    except (OSError, ValueError):
        return False


def stored_state(d: Path, ident: dict) -> tuple[dict | None, str | None]:
    """``(manifest, None)`` if a complete, verified study of identity ``ident`` is stored in ``d``;
    ``(None, why)`` if one is stored but fails verification; ``(None, None)`` if there is none."""
    if not ((d / store.RESULTS).is_file() and (d / store.IDENTITY).is_file()):
        return None, None
    if not _identity_matches(d, ident):
        return None, None
    try:
        m = manifest.load(d)
    except StudyError:
        return None, f"its {manifest.MANIFEST} is damaged"
    if m is None:
        return None, f"it has no {manifest.MANIFEST} (written by an older fipwc), so it cannot be verified"
    why = manifest.mismatch(d / store.RESULTS, (m.get("results") or {}).get("sha256"))
    if why:
        return None, why
    if m["results"]["rows"] != ident["runs"] or m["runs"] != ident["runs"]:
        return None, f"its manifest records {m['results']['rows']} rows, not runs={ident['runs']}"
    # The checksums only say that results.parquet is the manifest's: both may have been copied in from another
    # study. Every file must be of the study the folder names (identity, manifest, results and parts).
    why = store.study_id_problem(d, m, parts=True)
    if why:
        return None, why
    other = _other_code(m["parts"].values())
    if other:
        return None, f"{other} of its parts were computed by other fipwc code than this"
    return m, None


def _other_code(entries) -> int:
    """How many of the manifest ``entries`` were computed by code other than this (or record none)."""
    return sum(e.get("code") != code_version() for e in entries)


def start_manifest(d: Path, spec: StudySpec, chunk: int, resume: bool) -> dict:
    """The manifest this run continues (``resume``) or a new one; a fresh run deletes the old study's files."""
    parts = store.part_files(d)
    if not resume:
        # A fresh run replaces an earlier study of the same identity (say so: --resume would keep its parts).
        if parts and not (d / store.RESULTS).exists():
            info(f"Study {spec.study} has {len(parts)} chunk(s) stored from an unfinished run; starting over "
                 f"(--resume would continue from them)")
        for f in [*parts, d / store.RESULTS, d / store.SUMMARY_JSON, d / store.SUMMARY_MD, d / manifest.MANIFEST]:
            f.unlink(missing_ok=True)
        return manifest.new(spec.study, spec.runs, chunk)
    try:
        old = manifest.load(d)
    except StudyError as e:
        info(f"{e}; starting a new one: every stored part is recomputed")
        old = None
    if old is not None and (old["study"] != spec.study or old["runs"] != spec.runs):
        info(f"{d / manifest.MANIFEST} belongs to study {old['study']} ({old['runs']} runs), not this one; "
             f"starting a new one: every stored part is recomputed")
        old = None
    if old is None:
        if parts:
            info(f"Study {spec.study}: {len(parts)} stored part(s) are not in a manifest (written by an older fipwc "
                 f"or copied in), so they cannot be verified; recomputing them")
        return manifest.new(spec.study, spec.runs, chunk)
    if old["chunk_size"] != chunk and old["parts"]:
        info(f"Study {spec.study} was started with mc.chunk_size={old['chunk_size']} ({len(old['parts'])} part(s) "
             f"stored); continuing with that chunk size rather than {chunk} (it changes no number)")
    elif old["chunk_size"] != chunk:
        old["chunk_size"] = chunk
    old["results"] = None
    return old


def _foreign(path: Path, spec: StudySpec) -> str | None:
    got = store.written_by(path)
    return None if got == spec.study.encode() else f"{path.name} was written by another study ({got!r})"


def verified_parts(d: Path, spec: StudySpec, m: dict, report_unlisted: bool = True) -> set[int]:
    """The chunks whose parts the manifest lists with the expected run range and a matching SHA-256, written by
    this study (their Parquet metadata); every other listed part is dropped from ``m`` and recomputed, saying why.
    ``report_unlisted=False``: part files that ``m`` does not list are not reported (a shard's manifest lists
    only its own parts; the other shards' are theirs)."""
    chunk = m["chunk_size"]
    good, dropped = set(), []
    expected = {store.part_path(d, c).name: c for c in range(n_chunks(spec.runs, chunk))}
    for name, e in list(m["parts"].items()):
        c = expected.get(name)
        runs = chunk_runs(c, chunk, spec.runs) if c is not None else None
        if runs is None or (e["first"], e["stop"], e["rows"]) != (int(runs[0]), int(runs[-1]) + 1, len(runs)):
            why = f"{name} is not a part of this study's chunking"
        elif _other_code([e]):  # never mix the numbers of two versions of the code in one study
            why = f"{name} was computed by other fipwc code than this (another version, or another machine's install)"
        else:
            why = manifest.mismatch(store.part_path(d, c), e["sha256"]) or _foreign(store.part_path(d, c), spec)
        if why:
            del m["parts"][name]
            dropped.append(why)
        else:
            good.add(c)
    for why in dropped:
        info(f"Study {spec.study}: {why}; recomputing it")
    unlisted = [p.name for p in store.part_files(d) if p.name not in m["parts"]]
    if unlisted and m["parts"] and report_unlisted:
        info(f"Study {spec.study}: {len(unlisted)} part file(s) not in its manifest (a run killed as it wrote "
             f"them, or copied in): {', '.join(sorted(unlisted)[:3])}; recomputing them")
    return good


def read_verified_part(d: Path, c: int, spec: StudySpec, m: dict) -> pd.DataFrame:
    """Chunk ``c``'s part, once its SHA-256 matches the manifest and its metadata and rows are this study's."""
    path = store.part_path(d, c)
    e = m["parts"].get(path.name)
    why = manifest.mismatch(path, e and e["sha256"])
    if why:
        raise StudyError(f"study {spec.study}: {why} (changed while this run held the study's lock?); "
                         f"rerun with --resume to recompute it")
    t = store.read_table(path)
    meta = t.schema.metadata or {}
    if meta.get(manifest.META_STUDY) != spec.study.encode():
        raise StudyError(f"{path} was written by another study ({meta.get(manifest.META_STUDY)!r}); delete it and "
                         f"rerun with --resume")
    df = t.to_pandas()
    store.check_rows(df, path, spec.study, e["first"], e["stop"])
    return df
