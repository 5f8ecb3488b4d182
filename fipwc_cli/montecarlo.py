"""Monte Carlo studies: config → scenario + controller → chunked Parquet parts → summary.

A study is identified by a hash of everything that can change its numbers (:mod:`fipwc_cli.results.identity`).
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
from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers.registry import default_label
from fipwc_cli.errors import Interrupted, StudyError
from fipwc_cli.logs import info
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.results import lock, manifest, resume, store
from fipwc_cli.results.identity import IDENTITY_KEYS, StudySpec, identity, identity_hash  # noqa: F401 - re-exported
from fipwc_cli.results.resume import chunk_runs, n_chunks
from fipwc_cli.results.summary import study_summary, summary_markdown
from fipwc_cli.sim.batch import BatchResult, rollout
from fipwc_cli.sim.scenario import Scenario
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


def batch_frame(res: BatchResult, spec: StudySpec, sc: Scenario) -> pd.DataFrame:
    """One results row per run (schema in :mod:`fipwc_cli.results.schema`)."""
    plants = sc.plant.replace(**res.params)
    df = pd.DataFrame({
        "study": spec.study, "controller": spec.controller, "scenario": spec.scenario,
        "run": res.runs, "seed": spec.seed, **res.params,
        "open_loop_stable": open_loop_stable(plants),
        "reward": res.reward, "steps": res.steps, "diverged": res.diverged,
        "max_abs_phi_deg": res.max_abs_phi_deg, "max_abs_theta_deg": res.max_abs_theta_deg,
        "max_abs_z": res.max_abs_z, "rms_force": res.rms_force, "max_abs_force": res.max_abs_force,
        "saturated_frac": res.saturated_frac, "solver_failures": res.solver_failures,
    })
    store.finite_check(df)
    return df


# -- the scenario and controller: built once per process (the check's build is the run's) ------------------

_PREPARED: dict = {}  # at most one entry: the exact config's key -> (scenario, controller)


def _config_key(cfg: DictConfig) -> str | None:
    try:
        return OmegaConf.to_yaml(cfg, resolve=True)
    except Exception:  # an interpolation only Hydra resolves: nothing is kept for it
        return None


def prepare(cfg: DictConfig) -> None:
    """Build ``cfg``'s scenario and controller now (``fipwc mc``'s check does: a controller that cannot be built
    fails before Hydra makes a folder) and keep them for this process's next :func:`run_study` of exactly this
    config, which takes them instead of building its own (for MPC: one CasADi build and trial solve, not two)."""
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    _PREPARED.clear()
    key = _config_key(cfg)
    if key is not None:
        _PREPARED[key] = (sc, ctrl)


def _scenario_and_controller(cfg: DictConfig) -> tuple[Scenario, object]:
    """The prepared scenario and controller of ``cfg`` (taken: used once), else newly built ones."""
    got = _PREPARED.pop(_config_key(cfg), None) if _PREPARED else None
    if got is not None:
        return got
    sc = scenario_from_cfg(cfg)
    return sc, controller_from_cfg(cfg, sc)


_WORKER_CACHE: dict = {}


def _run_chunk(cfg_yaml: str, spec: StudySpec, c: int, threads: int) -> tuple[int, dict]:
    """Worker-process entry: simulate chunk ``c`` and write its part (the scenario and controller are
    built once per worker and cached); returns the chunk and its manifest entry."""
    key = hash(cfg_yaml)
    if key not in _WORKER_CACHE:
        import numba
        import torch

        torch.set_num_threads(threads)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        cfg = OmegaConf.create(cfg_yaml)
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = (cfg, *_scenario_and_controller(cfg))
    cfg, sc, ctrl = _WORKER_CACHE[key]
    runs = chunk_runs(c, int(cfg.mc.chunk_size), spec.runs)
    res = rollout(ctrl, sc, spec.seed, runs)
    return c, resume.write_part(spec.directory, c, runs, batch_frame(res, spec, sc), spec)


# -- summaries ------------------------------------------------------------------------------------------------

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


def _write_summary(d: Path, m: dict, df: pd.DataFrame, resamples: int) -> None:
    summ = study_summary(df, resamples)
    store.write_json(d / store.SUMMARY_JSON, summ)
    store.write_text(d / store.SUMMARY_MD, summary_markdown(summ))
    manifest.record_file(d, m, store.SUMMARY_JSON)
    manifest.record_file(d, m, store.SUMMARY_MD)


def _refresh_summary(d: Path, m: dict, resamples: int) -> None:
    """Recompute a reused study's summary from its (verified) results when it was made with another
    ``mc.bootstrap`` (the resample count changes only the CI, so it is not part of the identity), or when it
    does not match the manifest (damaged)."""
    why = _summary_problem(d, m, resamples)
    if why is None:
        return
    _write_summary(d, m, store.read_results(d), resamples)
    manifest.save(d, m)
    info(f"  its summary was recomputed with mc.bootstrap={resamples} ({why})")


# -- a study's run ----------------------------------------------------------------------------------------------

def run_study(cfg: DictConfig, resume_hint: str = "rerun the same command with --resume",
              spec: StudySpec | None = None) -> Path:
    """Run (or continue, with ``mc.resume``) the study ``cfg`` describes; returns its folder. A complete
    stored study of the same identity is reused (``mc.rerun`` recomputes it). ``spec`` is
    ``spec_from_cfg(cfg)`` when the caller has it (the identity is computed once per study).

    Chunks are simulated in this process, or with ``mc.workers > 1`` in that many worker processes;
    either way each chunk's part file is written atomically and the numbers are identical. The study's
    lock is held throughout: a second writer of the same study waits.
    """
    spec = spec_from_cfg(cfg) if spec is None else spec
    want = default_label(OmegaConf.to_container(cfg.controller, resolve=True))
    if spec.controller != want:
        info(f"Label {want!r} names the same numbers as the stored study {spec.study}: using it (a label changes "
             f"no number; pass mc.reuse_any_label=false for a copy under the new label)")
    with lock.exclusive(spec.directory, "Study"):
        return _run_locked(cfg, spec, resume_hint)


def _reuse_or_resume(cfg: DictConfig, spec: StudySpec) -> bool | None:
    """None when the complete stored study is reused (its summary refreshed if need be); else whether this run
    continues the stored parts (``mc.resume``, or a stored study that fails verification: rebuilt from them)."""
    if cfg.mc.get("rerun", False):
        return bool(cfg.mc.resume)
    d = spec.directory
    stored, why = resume.stored_state(d, spec.identity)
    if stored is not None:
        # Safe to reuse: the folder is keyed by a hash of everything that changes a number, and
        # results.parquet matches the manifest written after it, so the study is complete.
        info(f"Reusing the stored study {spec.study} ({spec.runs} runs, complete): {d}; "
             f"pass --rerun (mc.rerun=true) to recompute it")
        _refresh_summary(d, stored, int(cfg.mc.bootstrap))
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
    sc, ctrl = _scenario_and_controller(cfg)
    d.mkdir(parents=True, exist_ok=True)
    store.clean_temporaries(d)  # only this process writes the study (its lock): these are a dead run's
    m = resume.start_manifest(d, spec, int(cfg.mc.chunk_size), resuming)
    (d / store.RESULTS).unlink(missing_ok=True)
    store.write_text(d / store.CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    store.write_json(d / store.IDENTITY, spec.identity)
    done = resume.verified_parts(d, spec, m) if resuming else set()
    manifest.save(d, m)
    if m["chunk_size"] != int(cfg.mc.chunk_size):
        cfg = cfg.copy()
        OmegaConf.update(cfg, "mc.chunk_size", m["chunk_size"], force_add=True)
    _simulate(cfg, spec, sc, ctrl, m, done, resume_hint)
    _complete(spec, m, int(cfg.mc.bootstrap))
    return d


def _simulate(cfg: DictConfig, spec: StudySpec, sc: Scenario, ctrl, m: dict, done: set[int],
              resume_hint: str) -> None:
    """Simulate every chunk not in ``done`` (here, or in ``mc.workers`` processes), recording each part in
    the manifest as it is written; a first Ctrl-C stops after the running chunks (:class:`Interrupted`)."""
    from fipwc_cli.progress import progress_bar

    d, chunk = spec.directory, m["chunk_size"]
    total = n_chunks(spec.runs, chunk)
    todo = [c for c in range(total) if c not in done]
    steps = sc.sim.steps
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

        if workers <= 1:
            for c in todo:
                runs = chunk_runs(c, chunk, spec.runs)
                res = rollout(ctrl, sc, spec.seed, runs, on_step=lambda k, n=len(runs): advance(n))
                record(c, resume.write_part(d, c, runs, batch_frame(res, spec, sc), spec))
                if sig["hit"] and c != todo[-1]:
                    stop()
            return

        def finished(result: tuple[int, dict]) -> None:
            record(*result)
            advance(len(chunk_runs(result[0], chunk, spec.runs)) * steps)

        cfg_yaml, threads = OmegaConf.to_yaml(cfg, resolve=True), threads_per_worker(workers)
        run_parallel(_run_chunk, [(cfg_yaml, spec, c, threads) for c in todo], workers, sig, finished, stop)


def _complete(spec: StudySpec, m: dict, resamples: int) -> None:
    """Gather the verified parts into results.parquet (runs 0..N-1, each exactly once), with the summaries."""
    d = spec.directory
    frames = [resume.read_verified_part(d, c, spec, m) for c in range(n_chunks(spec.runs, m["chunk_size"]))]
    df = pd.concat(frames, ignore_index=True)
    store.check_rows(df, d / store.RESULTS, spec.study, 0, spec.runs)  # runs 0..N-1, each exactly once
    # Summaries first, results, then the manifest naming them: a study is complete once all three match.
    _write_summary(d, m, df, resamples)
    store.write_table(d / store.RESULTS, df, resume.part_meta(spec, df["run"].to_numpy()))
    m["results"] = manifest.entry(d / store.RESULTS, len(df))
    manifest.save(d, m)
