"""Study storage: one folder per study, one Parquet part file per chunk, written atomically.

Layout of a study folder::

    results.parquet      # all runs, written once every chunk exists: the only data file
    _parts/part-00000.parquet ...   # chunk c holds runs [c·chunk, (c+1)·chunk)
    _config.yaml         # the resolved config that produced it (written first)
    _identity.json       # the part of it that determines the numbers
    _summary.json, _summary.md

Names starting with ``_`` (and ``.``) are skipped by pyarrow's dataset discovery, so
``pandas.read_parquet(study_folder)`` returns exactly the study's rows, and an empty frame for an
unfinished study rather than part of it.

Every file is written to ``.<name>.tmp-<pid>`` and renamed into place, so a file
that exists under its final name is complete. A killed study leaves only whole
parts (and perhaps a stray temporary, hidden from readers, cleaned on resume).
"""


from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from fipwc_cli.errors import StudyError
from fipwc_cli.results.schema import SCHEMA

RESULTS = "results.parquet"
PARTS = "_parts"
CONFIG = "_config.yaml"
IDENTITY = "_identity.json"
SUMMARY_JSON = "_summary.json"
SUMMARY_MD = "_summary.md"
STUDY_FILES = (RESULTS, CONFIG, IDENTITY, SUMMARY_JSON, SUMMARY_MD)


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` then rename tmp → path (same directory, so the rename is atomic)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_table(path: Path, df: pd.DataFrame) -> None:
    """Write a results frame with the fixed schema (raises if a column is missing or non-finite)."""
    table = pa.Table.from_pandas(df, schema=SCHEMA, preserve_index=False)
    atomic_write(path, lambda p: pq.write_table(table, p))


def part_path(study_dir: Path, chunk: int) -> Path:
    return study_dir / PARTS / f"part-{chunk:05d}.parquet"


def clean_temporaries(study_dir: Path) -> None:
    for p in study_dir.rglob(".*.tmp-*"):
        p.unlink(missing_ok=True)


def read_part(path: Path) -> pd.DataFrame:
    """Read one part; raises :class:`StudyError` if it is corrupt or has the wrong schema."""
    try:
        t = pq.read_table(path)
    except Exception as e:
        raise StudyError(f"corrupt Parquet file {path}: {type(e).__name__}; delete it and rerun with "
                         f"--resume to recompute it") from None
    if t.schema.names != SCHEMA.names:
        raise StudyError(f"{path} does not have the fipwc results schema; delete it and rerun with --resume")
    return t.to_pandas()


def read_results(study_dir: Path) -> pd.DataFrame:
    """All runs of a finished study, sorted by run."""
    f = study_dir / RESULTS
    if not f.exists():
        raise StudyError(f"{study_dir} has no results.parquet (unfinished study); rerun it with --resume")
    return read_part(f)


def finite_check(df: pd.DataFrame) -> None:
    """Guard: no NaN or inf may reach a results file."""
    num = df.select_dtypes(include=[np.number])
    bad = ~np.isfinite(num.to_numpy(dtype=float))
    if bad.any():
        cols = sorted({num.columns[j] for j in np.nonzero(bad)[1]})
        raise StudyError(f"non-finite values in result column(s) {cols}; this is a bug, please report it")
