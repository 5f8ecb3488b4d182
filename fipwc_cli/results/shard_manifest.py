"""The shards' own manifests, ``<study>/_shards/shard-<i>-of-<S>.json``, as every reader of a study sees them.

Each shard of a study (:mod:`fipwc_cli.study_shards`) lists in its manifest the parts it has written: their run
range, rows, SHA-256 and CPU seconds, in the format of the study's ``_manifest.json`` entries
(:mod:`fipwc_cli.results.manifest`)::

    {"format": 1, "study": "<id>", "runs": N, "chunk_size": C, "parts": {"part-00003.parquet.part": {...}, ...}}

What a shard's manifest lists is not trusted: the study is assembled only from parts that verify
(:func:`fipwc_cli.results.resume.verified_parts`). The listing is enough for progress (:func:`progress`).
"""

from __future__ import annotations

import json
from pathlib import Path

from fipwc_cli.logs import info
from fipwc_cli.results import lease, manifest

SHARDS = "_shards"


def shard_file(d: Path, shard: int, shards: int) -> Path:
    return Path(d) / SHARDS / f"shard-{shard:04d}-of-{shards:04d}.json"


def read_shard_manifest(f: Path, study: str, runs: int, chunk: int, quiet: bool = False) -> dict:
    """The parts a shard's manifest lists, if it is a valid one of study ``study`` (``runs`` runs in chunks of
    ``chunk``), else none (saying why unless ``quiet``)."""
    try:
        m = json.loads(f.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, ValueError):
        if not quiet:
            info(f"{f} is damaged (not JSON); its parts are recomputed")
        return {}
    ok = (isinstance(m, dict) and m.get("study") == study and m.get("runs") == runs
          and m.get("chunk_size") == chunk and isinstance(m.get("parts"), dict))
    if not ok:
        if not quiet:
            info(f"{f} is not a shard manifest of study {study} with chunk size {chunk}; its parts are not used")
        return {}
    return m["parts"]


def listed_parts(d: Path, study: str, runs: int, chunk: int, quiet: bool = False) -> dict:
    """Every part that some shard's manifest lists (not yet verified; later files win on a name they share)."""
    out: dict = {}
    for f in sorted((Path(d) / SHARDS).glob("shard-*-of-*.json")):
        out.update(read_shard_manifest(f, study, runs, chunk, quiet))
    return out


def listed_runs(parts: dict, runs: int) -> int:
    """The runs that ``parts`` (manifest entries) hold, at most ``runs`` (for progress only: not verified)."""
    return min(runs, sum(int(e.get("rows", 0)) for e in parts.values() if isinstance(e, dict)))


def progress(d: Path) -> tuple[int, int, list[str]]:
    """An unfinished study's progress, from its manifests only (nothing verified): ``(runs listed by its parts,
    runs planned, shards running now)``; (0, 0, []) when it has no readable manifest."""
    d = Path(d)
    try:
        m = manifest.load(d)
    except Exception:  # a damaged manifest: no progress to show (its readers name it)
        m = None
    if m is None:
        return 0, 0, []
    parts = {**listed_parts(d, m["study"], m["runs"], m["chunk_size"], quiet=True), **m["parts"]}
    done = listed_runs(parts, m["runs"])
    running = lease.live_holders(d / SHARDS, f"shard-*{lease.SUFFIX}")
    return done, m["runs"], running
