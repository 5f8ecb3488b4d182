"""Monte Carlo studies: config → scenario + controller → chunked Parquet parts → summary.

A study is identified by a hash of every setting that can change its numbers (:mod:`fipwc_cli.results.identity`);
each part records the code that computed it, and parts of other code are recomputed, never used
(:mod:`fipwc_cli.results.code_version`).
Its folder is ``<mc.studies_dir>/<controller>-<scenario>-<hash12>``, so re-running the same config finds the
same folder: ``--resume`` continues it, and ``compare`` reuses it. Chunk size, worker count and resumption
never change a number (common random numbers keyed by (seed, run)).

Integrity (docs/reliability.md): one process writes a study at a time (a lock, :mod:`fipwc_cli.results.lock`;
a second writer waits). What a resume or a reuse may use is decided by :mod:`fipwc_cli.results.resume` from the
study's ``_manifest.json``; a damaged stored study is rebuilt from its verified parts, saying so. Chunks run in
this process or in worker processes (:mod:`fipwc_cli.workers`); a first Ctrl-C stops after the running chunks.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from fipwc_cli import config as C
from fipwc_cli import study_shards
from fipwc_cli.controllers.registry import default_label
from fipwc_cli.errors import Interrupted, UserError
from fipwc_cli.logs import info
from fipwc_cli.results import lease, lock, manifest, resume, store
from fipwc_cli.results.identity import IDENTITY_KEYS, StudySpec, identity, identity_hash  # noqa: F401 - re-exported
from fipwc_cli.results.resume import chunk_runs, n_chunks
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.study_chunks import (  # noqa: F401 - re-exported
    _PREPARED,
    batch_frame,
    chunk_frame,
    prepare,
    run_chunk,
    scenario_and_controller,
    write_chunk,
)
from fipwc_cli.study_finish import complete, refresh_summary
from fipwc_cli.workers import run_parallel, sigint_after_chunk, threads_per_worker


def spec_from_cfg(cfg: DictConfig) -> StudySpec:
    """The study ``cfg`` describes: its id and folder (an existing folder of the same identity under another
    label is that study, unless ``mc.reuse_any_label=false``), with its identity computed once."""
    C.check_mc(cfg)
    ident = identity(cfg)
    ctrl = default_label(OmegaConf.to_container(cfg.controller, resolve=True))
    scen = C.scenario_name(cfg)
    tail = f"-{scen}-{identity_hash(ident)}"
    sid = f"{ctrl}{tail}"
    root = Path(cfg.mc.studies_dir)
    if cfg.mc.get("reuse_any_label", True) and not (root / sid).exists() and root.is_dir():
        # The label leads the folder's name but changes no number: the same identity stored under another
        # label is that study, not a second copy. compare turns this off: its rows are its labels.
        same = sorted(d for d in root.glob(f"*{tail}") if (d / manifest.MANIFEST).is_file())
        if same:
            sid, ctrl = same[0].name, same[0].name[:-len(tail)]
    return StudySpec(study=sid, controller=ctrl, scenario=scen, seed=int(cfg.seed), runs=int(cfg.mc.runs),
                     directory=root / sid, identity=ident)


# -- a study's run ----------------------------------------------------------------------------------------------

def run_study(cfg: DictConfig, resume_hint: str = "rerun the same command with --resume",
              spec: StudySpec | None = None) -> Path:
    """Run (or continue, with ``mc.resume``) the study ``cfg`` describes; returns its folder. A complete
    stored study of the same identity is reused (``mc.rerun`` recomputes it). ``spec`` is
    ``spec_from_cfg(cfg)`` when the caller has it (the identity is computed once per study).

    Chunks are simulated in this process, with ``mc.workers > 1`` in that many worker processes, or with
    ``mc.backend=ray`` as Ray tasks (:mod:`fipwc_cli.study_ray`); with ``mc.shard=i`` this process computes
    only shard i of ``mc.shards`` (:mod:`fipwc_cli.study_shards`). Either way each chunk's part file is written
    atomically and the numbers are identical. The study's lock is held throughout: a second writer waits.
    """
    spec = spec_from_cfg(cfg) if spec is None else spec
    want = default_label(OmegaConf.to_container(cfg.controller, resolve=True))
    if spec.controller != want:
        info(f"Label {want!r} names the same numbers as the stored study {spec.study}: using it (a label changes "
             f"no number; pass mc.reuse_any_label=false for a copy under the new label)")
    if cfg.mc.get("shard") is not None:
        return study_shards.run_shard(cfg, spec)
    # The kernel's flock (released however its holder dies), and the study's lease that the shards take to start
    # and to assemble a study (it holds on network file systems too).
    with lock.exclusive(spec.directory, "Study"), lease.held(spec.directory / study_shards.STUDY_LEASE,
                                                              f"Study {spec.study}"):
        return _run_locked(cfg, spec, resume_hint)


def _reuse_or_resume(cfg: DictConfig, spec: StudySpec) -> bool | None:
    """None when the complete stored study is reused (its summary refreshed if need be); else whether this run
    continues the stored parts (``mc.resume``, or a stored study that fails verification: rebuilt from them)."""
    if cfg.mc.get("rerun", False):
        return bool(cfg.mc.resume)
    d = spec.directory
    stored, why = resume.stored_state(d, spec.identity)
    if stored is not None:
        # Safe to reuse: the folder is keyed by a hash of the configuration that changes a number, every part
        # was computed by this code (results/code_version.py), and results.parquet matches the manifest written
        # after it, so the study is complete.
        info(f"Reusing the stored study {spec.study} ({spec.runs} runs, complete): {d}; "
             f"pass --rerun (mc.rerun=true) to recompute it")
        refresh_summary(d, stored, int(cfg.mc.bootstrap))
        return None
    if why is not None:
        info(f"The stored study {spec.study} is not used: {why}; rebuilding it from its verified parts "
             f"(any other part is recomputed)")
        return True
    return bool(cfg.mc.resume)


def _run_locked(cfg: DictConfig, spec: StudySpec, resume_hint: str) -> Path:
    d = spec.directory
    if store.rename_legacy_parts(d):  # an older fipwc's part names: a `**/*.parquet` glob read them twice
        info(f"Study {spec.study}: its parts were renamed to part-*{store.PART_SUFFIX} (each run is now read once "
             f"by a **/*.parquet glob)")
    resuming = _reuse_or_resume(cfg, spec)
    if resuming is None:
        return d
    running = study_shards.running_shards(d)
    if running:
        raise UserError(f"study {spec.study} has shards running ({', '.join(running[:3])}); wait for them to "
                        f"finish (the last one assembles the study), or stop them, and rerun")
    sc, ctrl = scenario_and_controller(cfg)
    d.mkdir(parents=True, exist_ok=True)
    store.clean_temporaries(d)  # only this process writes the study (its lock): these are a dead run's
    m = resume.start_manifest(d, spec, int(cfg.mc.chunk_size), resuming)
    if resuming:
        study_shards.fold_shard_parts(d, spec, m)  # what the study's shards computed is used, once verified
    else:
        study_shards.remove_shard_files(d)
    (d / store.RESULTS).unlink(missing_ok=True)
    store.write_text(d / store.CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    store.write_json(d / store.IDENTITY, spec.identity)
    done = resume.verified_parts(d, spec, m) if resuming else set()
    manifest.save(d, m)
    if m["chunk_size"] != int(cfg.mc.chunk_size):
        cfg = cfg.copy()
        OmegaConf.update(cfg, "mc.chunk_size", m["chunk_size"], force_add=True)
    _simulate(cfg, spec, sc, ctrl, m, done, resume_hint)
    complete(spec, m, int(cfg.mc.bootstrap))
    return d


def _simulate(cfg: DictConfig, spec: StudySpec, sc: Scenario, ctrl, m: dict, done: set[int],
              resume_hint: str) -> None:
    """Simulate every chunk not in ``done`` (here, in ``mc.workers`` processes, or as Ray tasks), recording each
    part in the manifest as it is written; a first Ctrl-C stops after the running chunks (:class:`Interrupted`)."""
    from fipwc_cli.progress import progress_bar

    d, chunk = spec.directory, m["chunk_size"]
    total = n_chunks(spec.runs, chunk)
    todo = [c for c in range(total) if c not in done]
    steps = sc.sim.steps
    backend = cfg.mc.get("backend", "local")
    workers = min(int(cfg.mc.workers), len(todo)) if todo else 1
    with progress_bar(f"{spec.controller} / {spec.scenario}", total=spec.runs * steps,
                      enabled=bool(cfg.mc.progress)) as advance, sigint_after_chunk() as sig:
        advance(sum(len(chunk_runs(c, chunk, spec.runs)) for c in done) * steps)

        def stop() -> None:
            raise Interrupted(f"study {spec.study} stopped with {len(m['parts'])}/{total} chunks written; "
                              f"to continue, {resume_hint}")

        def record(c: int, entry: dict) -> None:
            m["parts"][store.part_path(d, c).name] = entry
            manifest.save(d, m)

        def finished(result: tuple[int, dict]) -> None:
            record(*result)
            advance(len(chunk_runs(result[0], chunk, spec.runs)) * steps)

        cfg_yaml = OmegaConf.to_yaml(cfg, resolve=True)
        if backend == "ray" and todo:
            from fipwc_cli.study_ray import run_ray

            def written(c: int, df: pd.DataFrame, cpu_s: float) -> None:
                finished((c, write_chunk(d, c, chunk_runs(c, chunk, spec.runs), df, spec, cpu_s)))

            run_ray(cfg_yaml, spec, todo, cfg.mc.get("ray_address"), int(cfg.mc.workers), sig, written, stop)
        elif workers <= 1:
            for c in todo:
                runs = chunk_runs(c, chunk, spec.runs)
                df, cpu_s = chunk_frame(ctrl, sc, spec, runs, on_step=lambda k, n=len(runs): advance(n))
                record(c, write_chunk(d, c, runs, df, spec, cpu_s))
                if sig["hit"] and c != todo[-1]:
                    stop()
        else:
            run_parallel(run_chunk, [(cfg_yaml, spec, c, threads_per_worker(workers)) for c in todo], workers,
                         sig, finished, stop)
