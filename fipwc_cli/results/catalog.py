"""Finding stored studies: the folders under a studies directory or a report, and their identities.

Read-only and Parquet/JSON only: the report renders from it, ``fipwc studies`` lists from it, and
``compare --from`` gathers a sweep with it. Nothing here simulates or imports command code.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from fipwc_cli.errors import StudyError
from fipwc_cli.results import store


def studies_in(src: Path) -> dict[str, Path]:
    """Study folders under ``src``: ``src/studies/*``, any folder with results.parquet, and the
    study folders named by ``study_dir.txt`` pointers (written by `fipwc mc` into its Hydra folder)."""
    found: dict[str, Path] = {}
    for d in sorted((src / "studies").glob("*")) if (src / "studies").is_dir() else []:
        if d.is_dir() and not (d / store.RESULTS).exists():
            raise store.StudyError(f"study {d} has no results.parquet (missing or unfinished); rerun "
                                   f"`fipwc compare` without --from, or remove that folder")
    for f in sorted(src.rglob(store.RESULTS)):
        found.setdefault(f.parent.name, f.parent)
    for ptr in sorted(src.rglob("study_dir.txt")):
        try:
            d = Path(ptr.read_text(encoding="utf-8").strip())
        except (OSError, ValueError):
            raise StudyError(f"{ptr} cannot be read as a study pointer (damaged); remove it") from None
        if (d / store.RESULTS).exists():
            found.setdefault(d.name, d)
        else:
            raise store.StudyError(f"{ptr} points to {d}, which has no results.parquet; rerun that study "
                                   f"(with --resume) or remove the pointer")
    return found


def load_identities(studies: dict[str, Path]) -> dict[str, dict]:
    out = {}
    for sid, d in studies.items():
        f = d / store.IDENTITY
        if not f.exists():
            raise store.StudyError(f"study {d} has no {store.IDENTITY}, so its config is unknown; rerun it")
        out[sid] = store.read_json(f, "study identity")
    return out


@dataclass(frozen=True)
class StoredStudy:
    """One folder of a studies directory, as ``fipwc studies`` lists it."""

    study: str
    directory: Path
    complete: bool  # results.parquet exists (it is written last)
    controller: str | None
    scenario: str | None
    runs: int | None  # the study's planned runs (from its identity)
    mean: float | None  # mean reward (complete studies only)
    date: datetime  # when it was last written
    problem: str | None = None  # why its files cannot be read or used (damaged, or another study's)


def _stored(d: Path) -> StoredStudy:
    problem = None
    try:
        ident = store.read_json(d / store.IDENTITY, "study identity")
    except StudyError as e:
        ident, problem = {}, str(e)
    complete = (d / store.RESULTS).is_file() and (d / store.SUMMARY_JSON).is_file()
    try:
        summ = store.read_json(d / store.SUMMARY_JSON, "study summary") if complete else {}
        mean = (summ.get("reward") or {}).get("mean") if isinstance(summ.get("reward"), dict) else None
        if complete and not isinstance(mean, int | float):
            raise StudyError(f"{d / store.SUMMARY_JSON} has no reward mean (damaged); rerun the study's `fipwc mc` "
                             f"command to rewrite it")
    except StudyError as e:
        summ, mean, problem = {}, None, problem or str(e)
    if problem is None:
        try:  # every file is this study's: a results.parquet, manifest or summary copied in is named here
            problem = store.study_id_problem(d, summary=True)
        except StudyError as e:
            problem = str(e)
    runs = ident.get("runs")
    stamp = (d / store.RESULTS) if complete else d
    # The folder name is <controller>-<scenario>-<hash>; the summary names them exactly when there is one.
    parts = d.name.rsplit("-", 2)
    name = lambda k, i: summ.get(k) if isinstance(summ.get(k), str) else (parts[i] if len(parts) == 3 else None)  # noqa: E731
    return StoredStudy(study=d.name, directory=d, complete=complete and problem is None,
                       controller=name("controller", 0), scenario=name("scenario", 1),
                       runs=runs if isinstance(runs, int) and not isinstance(runs, bool) else None, mean=mean,
                       date=datetime.fromtimestamp(stamp.stat().st_mtime), problem=problem)


def list_studies(studies_dir: Path) -> list[StoredStudy]:
    """Every study folder (one with an ``_identity.json``) under ``studies_dir``, newest first."""
    if not studies_dir.is_dir():
        return []
    found = [_stored(d) for d in studies_dir.iterdir() if d.is_dir() and (d / store.IDENTITY).is_file()]
    return sorted(found, key=lambda s: s.date, reverse=True)


def find_study(studies_dir: Path, sid: str) -> StoredStudy:
    """The study ``sid`` (its full id, or a prefix naming exactly one); :class:`StudyError` otherwise."""
    studies = list_studies(studies_dir)
    exact = [s for s in studies if s.study == sid]
    hits = exact or [s for s in studies if s.study.startswith(sid)]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        raise store.StudyError(f"no study {sid!r} in {studies_dir}; `fipwc studies` lists the stored ones "
                               f"(pass --studies-dir DIR for another folder)")
    raise store.StudyError(f"{sid!r} matches {len(hits)} studies ({', '.join(s.study for s in hits[:3])}, ...); "
                           f"give more of the id")
