"""A study's manifest, ``_manifest.json``: what its files must be, so that nothing damaged or foreign is used.

Written (atomically) by the one process holding the study's lock (:mod:`fipwc_cli.results.lock`)::

    {"format": 1, "study": "<id>", "runs": N, "chunk_size": C,
     "parts": {"part-00000.parquet.part": {"first": 0, "stop": C, "rows": C, "sha256": "..."}, ...},
     "results": {"rows": N, "sha256": "..."},          # once results.parquet is written
     "files": {"_summary.json": "<sha256>", "_summary.md": "<sha256>"}}

A part is recorded after its file is renamed into place, so a part missing from the manifest (a kill between
the two, or a file copied in) is recomputed, never used. Each part also carries the study id and its run range
in its Parquet metadata (:data:`META_STUDY`, :data:`META_FIRST`, :data:`META_STOP`). Every reader of a study
(reuse, ``--resume``, ``compare --from``, ``fipwc studies show``) checks the SHA-256 of what it reads against
the manifest, and that the manifest, the files' metadata and ``_identity.json`` are all of the study the folder
names (:func:`fipwc_cli.results.store.study_id_problem`): checksums alone pass a manifest copied in with its files.
"""

from __future__ import annotations

import json
from pathlib import Path

from fipwc_cli.errors import StudyError
from fipwc_cli.results.atomic import sha256_file, write_json

MANIFEST = "_manifest.json"
FORMAT = 1
META_STUDY, META_FIRST, META_STOP = b"fipwc.study", b"fipwc.first_run", b"fipwc.stop_run"


def new(study: str, runs: int, chunk_size: int) -> dict:
    return {"format": FORMAT, "study": study, "runs": int(runs), "chunk_size": int(chunk_size), "parts": {},
            "results": None, "files": {}}


def _valid(m) -> bool:
    if not (isinstance(m, dict) and m.get("format") == FORMAT and isinstance(m.get("study"), str)
            and isinstance(m.get("runs"), int) and isinstance(m.get("chunk_size"), int) and m["chunk_size"] > 0
            and isinstance(m.get("parts"), dict) and isinstance(m.get("files"), dict)
            and (m.get("results") is None or _entry_ok(m["results"]))):
        return False
    return all(_entry_ok(e) and isinstance(e.get("first"), int) and isinstance(e.get("stop"), int)
               for e in m["parts"].values())


def _entry_ok(e) -> bool:
    return isinstance(e, dict) and isinstance(e.get("sha256"), str) and isinstance(e.get("rows"), int)


def load(study_dir: Path) -> dict | None:
    """The manifest of ``study_dir`` (None if there is none); :class:`StudyError` naming it if it is garbage."""
    f = Path(study_dir) / MANIFEST
    if not f.is_file():
        return None
    try:
        m = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        m = None
    if not _valid(m):
        raise StudyError(f"{f} is not a valid fipwc study manifest (damaged); its study cannot be verified: "
                         f"rerun the study's `fipwc mc` command (its config is in _config.yaml)")
    return m


def save(study_dir: Path, m: dict) -> None:
    write_json(Path(study_dir) / MANIFEST, m)


def entry(path: Path, rows: int, **extra) -> dict:
    """The manifest entry of a file just written: its row count, SHA-256 and any extra fields."""
    return {**extra, "rows": int(rows), "sha256": sha256_file(path)}


def record_file(study_dir: Path, m: dict, name: str) -> None:
    """Record the SHA-256 of a small study file (the summaries) in ``m['files']`` (not saved)."""
    m["files"][name] = sha256_file(Path(study_dir) / name)


def mismatch(path: Path, sha: str | None) -> str | None:
    """Why ``path`` is not the file the manifest recorded (None when its SHA-256 is ``sha``)."""
    if sha is None:
        return f"{path.name} is not recorded in the study's {MANIFEST}"
    if not path.is_file():
        return f"{path.name} is missing"
    if sha256_file(path) != sha:
        return f"the SHA-256 of {path.name} does not match the study's {MANIFEST} (damaged or replaced)"
    return None
