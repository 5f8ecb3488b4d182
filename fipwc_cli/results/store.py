"""Study storage: one folder per study, one Parquet part file per chunk, written atomically.

Layout of a study folder::

    results.parquet      # all runs, written once every chunk exists: the only file named *.parquet
    _parts/part-00000.parquet.part ...   # chunk c holds runs [c·chunk, (c+1)·chunk) (Parquet files)
    _config.yaml         # the resolved config that produced it (written first)
    _identity.json       # the part of it that determines the numbers
    _summary.json, _summary.md
    _manifest.json       # each part's run range, rows and SHA-256, and results.parquet's (written last)

Names starting with ``_`` (and ``.``) are skipped by pyarrow's dataset discovery, so
``pandas.read_parquet(study_folder)`` returns exactly the study's rows, and an empty frame for an
unfinished study rather than part of it. The parts do not end in ``.parquet``, so a glob such as DuckDB's
``read_parquet('studies/**/*.parquet')`` or polars' ``pl.read_parquet('studies/**/*.parquet')`` finds each run
once (in ``results.parquet``) and nothing of an unfinished study. Studies written before that (parts named
``part-NNNNN.parquet``) have their parts renamed by the next ``fipwc mc`` of the study (:func:`rename_legacy_parts`).

Every file is written to ``.<name>.tmp-<pid>``, fsynced and renamed into place
(:mod:`fipwc_cli.results.atomic`), so a file that exists under its final name is complete. A killed study
leaves only whole parts (and perhaps a stray temporary, hidden from readers, cleaned on resume).
``_manifest.json`` (:mod:`fipwc_cli.results.manifest`) records every part's run range, row count and SHA-256
and those of results.parquet; :func:`read_results` uses a study only if they match.
"""


from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from fipwc_cli.errors import StudyError
from fipwc_cli.results import manifest
from fipwc_cli.results.atomic import atomic_write, write_json, write_text  # noqa: F401 - the store's writers
from fipwc_cli.results.identity import hash_of_study, identity_hash, valid_runs
from fipwc_cli.results.schema import SCHEMA

RESULTS = "results.parquet"
PARTS = "_parts"
CONFIG = "_config.yaml"
IDENTITY = "_identity.json"
SUMMARY_JSON = "_summary.json"
SUMMARY_MD = "_summary.md"
STUDY_FILES = (RESULTS, CONFIG, IDENTITY, SUMMARY_JSON, SUMMARY_MD, manifest.MANIFEST)


def write_table(path: Path, df: pd.DataFrame, metadata: dict[bytes, bytes] | None = None) -> None:
    """Write a results frame with the fixed schema (raises if a column is missing or non-finite); ``metadata``
    is added to the Parquet schema metadata (the study id and run range, :mod:`.manifest`)."""
    table = pa.Table.from_pandas(df, schema=SCHEMA, preserve_index=False)
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
    atomic_write(path, lambda p: pq.write_table(table, p))


PART_SUFFIX = ".parquet.part"  # Parquet files, but not matched by a `**/*.parquet` glob: each run is read once
PART_GLOB = f"part-*{PART_SUFFIX}"
LEGACY_PART_GLOB = "part-*.parquet"  # the parts' name before: a glob read them beside results.parquet


def part_path(study_dir: Path, chunk: int) -> Path:
    return study_dir / PARTS / f"part-{chunk:05d}{PART_SUFFIX}"


def part_files(study_dir: Path) -> list[Path]:
    """The part files stored in ``study_dir`` (under either name), sorted."""
    d = Path(study_dir) / PARTS
    return sorted([*d.glob(PART_GLOB), *d.glob(LEGACY_PART_GLOB)])


def rename_legacy_parts(study_dir: Path) -> int:
    """Give the parts of a study written by an older fipwc (``part-NNNNN.parquet``) their current name, and
    the manifest's entries with them (same bytes, so the same SHA-256); returns how many were renamed. Called
    only by the study's writer, under its lock. A kill between the renames and the manifest leaves parts the
    manifest does not name: a resume recomputes them, never uses them unverified."""
    d = Path(study_dir) / PARTS
    old = sorted(d.glob(LEGACY_PART_GLOB))
    if not old:
        return 0
    try:
        m = manifest.load(study_dir)
    except StudyError:
        m = None  # a damaged manifest: its parts are recomputed anyway
    for f in old:
        os.replace(f, f.with_name(f.stem + PART_SUFFIX))
    if m is not None:
        m["parts"] = {(Path(k).stem + PART_SUFFIX if k.endswith(".parquet") else k): e for k, e in m["parts"].items()}
        manifest.save(study_dir, m)
    return len(old)


def clean_temporaries(study_dir: Path) -> None:
    for p in study_dir.rglob(".*.tmp-*"):
        p.unlink(missing_ok=True)


def read_table(path: Path) -> pa.Table:
    """Read one part or results file as a table; :class:`StudyError` if it is corrupt or its columns are not
    the results schema's (names and types)."""
    try:
        t = pq.read_table(path)
    except Exception as e:
        raise StudyError(f"corrupt Parquet file {path}: {type(e).__name__}; delete it and rerun with "
                         f"--resume to recompute it") from None
    if t.schema.names != SCHEMA.names:
        raise StudyError(f"{path} does not have the fipwc results schema; delete it and rerun with --resume")
    bad = [f"{f.name} ({f.type}, not {SCHEMA.field(f.name).type})" for f in t.schema
           if _plain(f.type) != SCHEMA.field(f.name).type]
    if bad:
        raise StudyError(f"{path} has column(s) of the wrong type: {', '.join(bad[:3])}; it was not written by "
                         f"fipwc: delete it and rerun the study")
    return t


def _plain(t: pa.DataType) -> pa.DataType:
    return pa.string() if pa.types.is_large_string(t) else t  # pandas may write strings as large_string


def read_part(path: Path) -> pd.DataFrame:
    """Read one part; raises :class:`StudyError` if it is corrupt or has the wrong schema."""
    return read_table(path).to_pandas()


def read_json(path: Path, what: str = "file") -> dict:
    """A JSON object from ``path``; :class:`StudyError` naming the file if it is missing or garbage."""
    try:
        obj = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"{path} is missing; rerun the study's `fipwc mc` command to rewrite it") from None
    except (OSError, ValueError):
        obj = None
    if not isinstance(obj, dict):
        raise StudyError(f"{path} is not a valid {what} (damaged JSON); rerun the study's `fipwc mc` command "
                         f"(mc.rerun=true) to rewrite it")
    return obj


def planned_runs(study_dir: Path) -> int:
    """The runs the study's identity asks for; :class:`StudyError` naming ``_identity.json`` if unreadable."""
    ident = read_json(study_dir / IDENTITY, "study identity")
    runs = ident.get("runs")
    if not valid_runs(runs):
        raise StudyError(f"{study_dir / IDENTITY} has no valid 'runs' (got {runs!r}); rerun the study")
    return runs


def check_rows(df: pd.DataFrame, path: Path, study: str, first: int, stop: int) -> None:
    """Runs ``first .. stop-1`` appear exactly once and in order, all of study ``study``; else StudyError."""
    runs = df["run"].to_numpy()
    if len(runs) != stop - first or not np.array_equal(runs, np.arange(first, stop)):
        raise StudyError(f"{path} holds {len(runs)} rows that are not runs {first}..{stop - 1} each once "
                         f"(a foreign, truncated or mixed file); delete it and rerun the study")
    ids = df["study"].unique()
    if len(ids) and (len(ids) != 1 or ids[0] != study):
        raise StudyError(f"{path} holds rows of study {ids[0]!r}, not {study!r} (a foreign file); delete it "
                         f"and rerun the study")


def written_by(path: Path) -> bytes | None:
    """The study id in a part's or results file's Parquet metadata (None if it has none or cannot be read)."""
    try:
        return (pq.read_schema(path).metadata or {}).get(manifest.META_STUDY)
    except Exception:
        return None


def study_id_problem(study_dir: Path, m: dict | None = None, *, parts: bool = False,
                     summary: bool = False) -> str | None:
    """Why the files of ``study_dir`` are not all of the study its folder names (None when they agree): the
    folder's name ends with the hash of ``_identity.json``, and the manifest's ``study``, the study id in
    results.parquet's Parquet metadata (with ``parts``, in each part's the manifest lists; with ``summary``,
    ``_summary.json``'s ``study``) are the folder's name. A file copied in from another study fails here, named.
    ``m`` is the study's manifest when the caller has loaded it; a missing file is not checked here."""
    d = Path(study_dir)
    sid = d.name
    if (d / IDENTITY).is_file():
        h = identity_hash(read_json(d / IDENTITY, "study identity"))
        if h != hash_of_study(sid):
            return (f"{d / IDENTITY} is not the identity of study {sid} (its hash is {h}: copied from another "
                    f"study, or edited)")
    m = manifest.load(d) if m is None else m
    if m is None:
        return None
    if m["study"] != sid:
        return f"{d / manifest.MANIFEST} belongs to study {m['study']}, not {sid} (copied from another study?)"
    files = [d / RESULTS, *((d / PARTS / name for name in sorted(m["parts"])) if parts else ())]
    for f in files:
        if f.is_file() and (got := written_by(f)) != sid.encode():
            if got is None:
                return f"{f} records no study id in its Parquet metadata (not written by fipwc's study {sid})"
            return (f"{f} was written by another study ({got.decode(errors='replace')}), not {sid} (copied from "
                    f"another study?)")
    if summary and (d / SUMMARY_JSON).is_file():
        got = read_json(d / SUMMARY_JSON, "study summary").get("study")
        if got != sid:
            return f"{d / SUMMARY_JSON} is the summary of study {got}, not {sid} (copied from another study?)"
    return None


def read_results(study_dir: Path) -> pd.DataFrame:
    """All runs of a finished study, sorted by run, once verified: results.parquet's SHA-256 matches the
    manifest, its files are all of the study the folder names (:func:`study_id_problem`), it holds runs 0..N-1
    exactly once (N from ``_identity.json``), all of this study."""
    study_dir = Path(study_dir)
    f = study_dir / RESULTS
    if not f.exists():
        raise StudyError(f"{study_dir} has no results.parquet (unfinished study); rerun it with --resume")
    t = read_table(f)
    m = manifest.load(study_dir)
    if m is None:
        raise StudyError(f"{study_dir} has no {manifest.MANIFEST}, so {f.name} cannot be verified (written by an "
                         f"older fipwc, or damaged); rerun the study's `fipwc mc` command with --rerun")
    why = manifest.mismatch(f, (m.get("results") or {}).get("sha256"))
    if why:
        raise StudyError(f"{f}: {why}; it is not used: rerun the study's `fipwc mc` command (with --resume "
                         f"it is rebuilt from its verified parts)")
    why = study_id_problem(study_dir, m)
    if why:
        raise StudyError(f"{why}; the study is not used: rerun its `fipwc mc` command (it is rebuilt, recomputing "
                         f"what is not its own)")
    runs = planned_runs(study_dir)
    df = t.to_pandas()
    if len(df) != runs:
        raise StudyError(f"{f} holds {len(df)} rows but its study has runs={runs} ({study_dir / IDENTITY}); "
                         f"it is incomplete or foreign: rerun the study")
    check_rows(df, f, m["study"], 0, runs)
    return df


def finite_check(df: pd.DataFrame) -> None:
    """Guard: no NaN or inf may reach a results file."""
    num = df.select_dtypes(include=[np.number])
    bad = ~np.isfinite(num.to_numpy(dtype=float))
    if bad.any():
        cols = sorted({num.columns[j] for j in np.nonzero(bad)[1]})
        raise StudyError(f"non-finite values in result column(s) {cols}; this is a bug, please report it")
