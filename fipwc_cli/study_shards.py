"""The shards of one study: separate processes or machines computing one study's chunks into one folder.

With ``mc.shards=S mc.shard=i`` a process computes the chunks ``c`` with ``c mod S = i`` of the study its config
names (the same folder for every shard: the identity does not include the sharding), on a file system the shards
share. Chunks are interleaved, so shards of a study whose runs cost unequal time (MPC) get similar work.

Files, under the study folder (names starting with ``_`` are skipped by pyarrow and the catalog)::

    _shards/shard-0003-of-0016.json   # shard 3's manifest: its parts' run ranges, rows, SHA-256, CPU seconds
    _shards/shard-0003.lease/         # its lock while it runs (:mod:`fipwc_cli.results.lease`)
    _study.lease/                     # the study's lock, held briefly to start the study and to assemble it

* **One writer per file.** A shard writes only its own chunks' parts (disjoint by construction) and its own
  manifest, under its own lease; the study's ``_manifest.json``, ``results.parquet`` and summaries are written
  only under the study's lease. The leases rely on atomic ``mkdir`` and ``rename``, not ``flock``, so they hold on
  network file systems too (:mod:`fipwc_cli.results.lease`).
* **Resume.** A shard that dies is redone by running it again: the parts its manifest lists are verified
  (SHA-256, run range, the study id in the file) and kept, the rest recomputed. The chunk size is the study's
  (the first shard to start fixes it in ``_manifest.json``; later ones take it from there).
* **Assembly.** After its chunks, a shard takes the study's lease and gathers every listed part (from every
  shard's manifest and the study's); when each of runs 0..N-1 is there exactly once, verified, it writes
  ``results.parquet`` (:func:`fipwc_cli.study_finish.complete`): the last shard to finish assembles the study.
  ``fipwc mc`` of the same study without ``mc.shard`` and with ``--resume`` assembles it too, computing any chunk
  that no shard has (:func:`fold_shard_parts`). A damaged part is never merged: it fails verification, and the
  study stays incomplete until a resume recomputes it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.errors import StudyError
from fipwc_cli.logs import info
from fipwc_cli.results import lease, manifest, resume, store
from fipwc_cli.results.atomic import write_json
from fipwc_cli.results.identity import StudySpec
from fipwc_cli.results.resume import chunk_runs, n_chunks
from fipwc_cli.results.shard_manifest import SHARDS, listed_parts, listed_runs, read_shard_manifest, shard_file
from fipwc_cli.study_chunks import chunk_frame, scenario_and_controller, write_chunk
from fipwc_cli.study_finish import complete, refresh_summary

STUDY_LEASE = "_study"


def shard_chunks(total: int, shards: int, shard: int) -> list[int]:
    """The chunks of shard ``shard`` of ``shards``: those with ``c mod shards = shard``."""
    return [c for c in range(total) if c % shards == shard]


def fold_shard_parts(d: Path, spec: StudySpec, m: dict) -> None:
    """Add the parts listed by the shards' manifests to the study's manifest ``m`` (a part the study already lists
    keeps its entry); they are verified with the others before use (:func:`resume.verified_parts`)."""
    for name, e in listed_parts(d, spec.study, spec.runs, m["chunk_size"]).items():
        m["parts"].setdefault(name, e)


def running_shards(d: Path) -> list[str]:
    """The shards of the study in ``d`` whose leases are held now (by a live process, as far as can be told)."""
    return lease.live_holders(Path(d) / SHARDS, f"shard-*{lease.SUFFIX}")


def remove_shard_files(d: Path) -> None:
    """A fresh (not resumed) one-process run starts over: the shards' manifests go with the parts."""
    shutil.rmtree(Path(d) / SHARDS, ignore_errors=True)


def _start(cfg: DictConfig, spec: StudySpec) -> int | None:
    """Under the study's lease: None if the complete study is stored (reused); else the study's files are
    started if need be and its chunk size is returned (the one it was started with)."""
    d = spec.directory
    stored, _why = resume.stored_state(d, spec.identity)
    if stored is not None:
        info(f"Reusing the stored study {spec.study} ({spec.runs} runs, complete): {d}")
        refresh_summary(d, stored, int(cfg.mc.bootstrap))
        return None
    try:
        m = manifest.load(d)
    except StudyError as e:
        info(f"{e}; starting a new one (every part is verified before use)")
        m = None
    if m is None or m["study"] != spec.study or m["runs"] != spec.runs:
        m = manifest.new(spec.study, spec.runs, int(cfg.mc.chunk_size))
    m["results"] = None
    if not (d / store.CONFIG).is_file():
        store.write_text(d / store.CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    store.write_json(d / store.IDENTITY, spec.identity)
    manifest.save(d, m)
    return m["chunk_size"]


def _my_parts(d: Path, spec: StudySpec, chunk: int, f: Path) -> tuple[dict, set[int]]:
    """This shard's manifest and the chunks it lists that verify (the others are dropped, saying why)."""
    sm = {"format": 1, "study": spec.study, "runs": spec.runs, "chunk_size": chunk,
          "parts": read_shard_manifest(f, spec.study, spec.runs, chunk)}
    good = resume.verified_parts(d, spec, sm, report_unlisted=False)
    return sm, good


def _compute(cfg: DictConfig, spec: StudySpec, chunk: int, shards: int, shard: int, held: lease.Lease) -> int:
    """Compute this shard's missing chunks under its lease; returns how many it computed."""
    from fipwc_cli.progress import progress_bar

    d = spec.directory
    f = shard_file(d, shard, shards)
    sm, good = _my_parts(d, spec, chunk, f)
    mine = shard_chunks(n_chunks(spec.runs, chunk), shards, shard)
    todo = [c for c in mine if c not in good]
    if not todo:
        return 0
    if chunk != int(cfg.mc.chunk_size):
        info(f"Study {spec.study} was started with mc.chunk_size={chunk}; shard {shard} uses it (it changes no number)")
    sc, ctrl = scenario_and_controller(cfg)
    # The bar counts the whole study's runs, every shard's (as their manifests list them), so each shard's log
    # shows the study's progress, its rate and the time left, not only its own.
    with progress_bar(f"{spec.controller} / {spec.scenario} (shard {shard} of {shards})", total=spec.runs,
                      enabled=bool(cfg.mc.progress), unit="runs") as advance:
        shown = [listed_runs(listed_parts(d, spec.study, spec.runs, chunk, quiet=True), spec.runs)]
        advance(shown[0])
        for c in todo:
            runs = chunk_runs(c, chunk, spec.runs)
            df, cpu_s = chunk_frame(ctrl, sc, spec, runs)
            entry = write_chunk(d, c, runs, df, spec, cpu_s)
            held.check()  # a lease lost while computing: stop before writing a manifest
            sm["parts"][store.part_path(d, c).name] = entry
            write_json(f, sm)
            now = listed_runs(listed_parts(d, spec.study, spec.runs, chunk, quiet=True), spec.runs)
            advance(max(0, now - shown[0]))
            shown[0] = max(now, shown[0])
    return len(todo)


# A shard holds the study's lease only to start the study or to assemble it: another shard waits seconds, not for
# the study to finish (which the default message would say).
_BRIEF = "waiting while it starts or assembles the study (seconds), then this shard computes its own chunks"


def assemble(cfg: DictConfig, spec: StudySpec) -> bool:
    """Under the study's lease: complete the study if every chunk has a verified part listed by a shard or the
    study; returns whether the study is complete (it may have been completed by another shard before)."""
    d = spec.directory
    with lease.held(d / STUDY_LEASE, f"Study {spec.study}", waiting=_BRIEF):
        if resume.stored_state(d, spec.identity)[0] is not None:
            return True
        m = manifest.load(d) or manifest.new(spec.study, spec.runs, int(cfg.mc.chunk_size))
        fold_shard_parts(d, spec, m)
        good = resume.verified_parts(d, spec, m, report_unlisted=False)
        total = n_chunks(spec.runs, m["chunk_size"])
        if len(good) < total:
            manifest.save(d, m)
            done = sum(len(chunk_runs(c, m["chunk_size"], spec.runs)) for c in good)
            info(f"Study {spec.study}: {len(good)}/{total} chunks ({done:,}/{spec.runs:,} runs) are done; it is "
                 f"assembled by the last shard to finish, or by the same `fipwc mc` command with --resume and "
                 f"without mc.shard (it computes what is missing)")
            return False
        complete(spec, m, int(cfg.mc.bootstrap))
        info(f"Study {spec.study}: all {total} chunks are there and verified; results.parquet written")
        return True


def run_shard(cfg: DictConfig, spec: StudySpec) -> Path:
    """Compute shard ``mc.shard`` of ``mc.shards`` of the study ``spec``, then assemble the study if it is the
    last part missing; returns the study's folder."""
    shards, shard = int(cfg.mc.shards), int(cfg.mc.shard)
    d = spec.directory
    d.mkdir(parents=True, exist_ok=True)
    with lease.held(d / STUDY_LEASE, f"Study {spec.study}", waiting=_BRIEF):
        chunk = _start(cfg, spec)
    if chunk is None:
        return d
    with lease.held(d / SHARDS / f"shard-{shard:04d}", f"Shard {shard}/{shards} of study {spec.study}",
                    wait=False) as held:
        computed = _compute(cfg, spec, chunk, shards, shard, held)
    info(f"Shard {shard}/{shards} of study {spec.study}: {computed} chunk(s) computed, "
         f"{len(shard_chunks(n_chunks(spec.runs, chunk), shards, shard)) - computed} verified from before")
    assemble(cfg, spec)
    return d
