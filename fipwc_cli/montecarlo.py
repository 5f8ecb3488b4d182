"""Monte Carlo studies: config → scenario + controller → chunked Parquet parts → summary.

A study is identified by a hash of everything that can change its numbers
(seed, runs, plant, disturbance, uncertainty, sim, controller, and the policy
file's content for ``controller=policy``). Its folder is
``<mc.studies_dir>/<controller>-<scenario>-<hash12>``, so re-running the same
config finds the same folder: ``--resume`` continues it, and ``compare`` reuses it.
Chunk size, worker count and resumption never change a number (common random
numbers keyed by (seed, run)).

Integrity (README "Robustness"): one process writes a study at a time (a lock, :mod:`fipwc_cli.results.lock`;
a second writer waits). The study's ``_manifest.json`` (:mod:`fipwc_cli.results.manifest`) records each part's
run range, row count and SHA-256 as it is written; a resume uses only the parts it lists whose checksums match
(any other is recomputed, saying so), continues with the chunk size the study was started with, and the study
is complete only when runs 0..N-1 appear exactly once. A stored study is reused only if results.parquet
matches the manifest; a damaged one is rebuilt from its verified parts, saying so.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sys
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from fipwc_cli import config as C
from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers.registry import default_label
from fipwc_cli.errors import Interrupted, StudyError
from fipwc_cli.logs import info
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.results import lock, manifest, store
from fipwc_cli.results.atomic import sha256_file
from fipwc_cli.results.summary import study_summary, summary_markdown
from fipwc_cli.sim.batch import BatchResult, rollout
from fipwc_cli.sim.scenario import Scenario

IDENTITY_KEYS = ("seed", "plant", "disturbance", "uncertainty", "sim", "controller")


def identity(cfg: DictConfig) -> dict:
    """The part of the config that determines a study's numbers (plus the policy file digest)."""
    ident = {k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k]
             for k in IDENTITY_KEYS}
    ident["runs"] = int(cfg.mc.runs)
    # The label names a study, it changes no number: `evaluate shipped:ddpg` (no label) and `mc -c ddpg`
    # (label ddpg) are one policy, one hash. It still leads the study id, so two labels never share a folder.
    # (Kept as None rather than dropped, so the hashes of unlabelled controllers did not change.)
    ident["controller"]["label"] = None
    path = ident["controller"].get("path")
    if ident["controller"].get("name") == "policy" and path:
        from fipwc_cli.controllers.policy import resolve_path

        # The model's content, not its path, identifies the study (shipped:NAME included).
        f = resolve_path(str(path))
        ident["controller"] = {**ident["controller"], "path": None, "sha256": sha256_file(f)}
        from fipwc_cli.controllers.zoo import stats_file

        stats = stats_file(f)
        if stats is not None:  # the frozen observation normalisation changes every action
            ident["controller"]["normalization_sha256"] = sha256_file(stats)
    if ident["controller"].get("precision") == "float64":
        # The default, dropped so the hashes of studies made before the option existed did not change.
        ident["controller"].pop("precision")
    # Presentation-only names do not change numbers.
    ident["disturbance"].pop("name", None)
    ident["uncertainty"].pop("name", None)
    return ident


def identity_hash(ident: dict) -> str:
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class StudySpec:
    study: str
    controller: str
    scenario: str
    seed: int
    runs: int
    directory: Path


def spec_from_cfg(cfg: DictConfig) -> StudySpec:
    C.check_mc(cfg)
    ident = identity(cfg)
    ctrl = default_label(OmegaConf.to_container(cfg.controller, resolve=True))
    scen = C.scenario_name(cfg)
    tail = f"-{scen}-{identity_hash(ident)}"
    sid = f"{ctrl}{tail}"
    root = Path(cfg.mc.studies_dir)
    if cfg.mc.get("reuse_any_label", True) and not (root / sid).exists() and root.is_dir():
        # The label leads the folder's name but changes no number: the same identity stored under another
        # label is that study (issue 24), not a second copy. compare turns this off: its rows are its labels.
        same = sorted(d for d in root.glob(f"*{tail}") if (d / manifest.MANIFEST).is_file())
        if same:
            sid, ctrl = same[0].name, same[0].name[:-len(tail)]
    return StudySpec(study=sid, controller=ctrl, scenario=scen, seed=int(cfg.seed), runs=int(cfg.mc.runs),
                     directory=root / sid)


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


@contextmanager
def _sigint_after_chunk():
    """Turn the first Ctrl-C into a flag checked between chunks; a second one aborts at once."""
    state = {"hit": False}
    if not hasattr(signal, "SIGINT") or signal.getsignal(signal.SIGINT) is None:
        yield state
        return

    def handler(signum, frame):
        if state["hit"]:
            raise KeyboardInterrupt
        state["hit"] = True
        print("\nInterrupted: finishing the current chunk (Ctrl-C again to abort now)...", file=sys.stderr)

    try:
        old = signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread (e.g. a launcher's worker thread)
        yield state
        return
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, old)


_WORKER_CACHE: dict = {}


def _chunk_runs(c: int, chunk: int, runs: int) -> np.ndarray:
    return np.arange(c * chunk, min((c + 1) * chunk, runs))


def _part_meta(spec: StudySpec, runs: np.ndarray) -> dict[bytes, bytes]:
    return {manifest.META_STUDY: spec.study.encode(), manifest.META_FIRST: str(int(runs[0])).encode(),
            manifest.META_STOP: str(int(runs[-1]) + 1).encode()}


def _write_part(d: Path, c: int, runs: np.ndarray, df: pd.DataFrame, spec: StudySpec) -> dict:
    """Write chunk ``c``'s part; returns its manifest entry (run range, rows, SHA-256)."""
    path = store.part_path(d, c)
    store.write_table(path, df, _part_meta(spec, runs))
    return manifest.entry(path, len(df), first=int(runs[0]), stop=int(runs[-1]) + 1)


def _die_with_parent(parent: int) -> None:
    """Worker-process initializer: end this worker when its parent dies (a SIGKILL of ``fipwc mc`` leaves no
    orphan writing parts), and leave Ctrl-C to the parent (it stops the study after the running chunks)."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: the kernel kills us with the parent
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:  # every platform: poll the parent's pid
        import time

        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="fipwc-parent-watch", daemon=True).start()


def _run_chunk(cfg_yaml: str, c: int, threads: int) -> tuple[int, dict]:
    """Worker-process entry: simulate chunk ``c`` and write its part (the scenario and controller are
    built once per worker and cached); returns the chunk and its manifest entry."""
    key = hash(cfg_yaml)
    if key not in _WORKER_CACHE:
        import numba
        import torch

        torch.set_num_threads(threads)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        cfg = OmegaConf.create(cfg_yaml)
        spec, sc = spec_from_cfg(cfg), scenario_from_cfg(cfg)
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = (cfg, spec, sc, controller_from_cfg(cfg, sc))
    cfg, spec, sc, ctrl = _WORKER_CACHE[key]
    runs = _chunk_runs(c, int(cfg.mc.chunk_size), spec.runs)
    res = rollout(ctrl, sc, spec.seed, runs)
    return c, _write_part(spec.directory, c, runs, batch_frame(res, spec, sc), spec)


def _summary_problem(d: Path, m: dict, resamples: int) -> str | None:
    """Why the stored summary must be recomputed (None if it matches the manifest and ``mc.bootstrap``)."""
    for name in (store.SUMMARY_JSON, store.SUMMARY_MD):
        why = manifest.mismatch(d / name, m["files"].get(name))
        if why:
            return why
    try:
        had = store.read_json(d / store.SUMMARY_JSON).get("bootstrap_resamples")
    except StudyError as e:
        return str(e)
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
    return m, None


def stored_complete(d: Path, ident: dict) -> bool:
    """A complete, verified study of identity ``ident`` is stored in ``d``."""
    return stored_state(d, ident)[0] is not None


def run_study(cfg: DictConfig, resume_hint: str = "rerun the same command with --resume") -> Path:
    """Run (or continue, with ``mc.resume``) the study ``cfg`` describes; returns its folder. A complete
    stored study of the same identity is reused (``mc.rerun`` recomputes it).

    Chunks are simulated in this process, or with ``mc.workers > 1`` in that many worker processes;
    either way each chunk's part file is written atomically and the numbers are identical. The study's
    lock is held throughout: a second writer of the same study waits.
    """
    spec = spec_from_cfg(cfg)
    want = default_label(OmegaConf.to_container(cfg.controller, resolve=True))
    if spec.controller != want:
        info(f"Label {want!r} names the same numbers as the stored study {spec.study}: using it (a label changes "
             f"no number; pass mc.reuse_any_label=false for a copy under the new label)")
    with lock.exclusive(spec.directory, "Study"):
        return _run_locked(cfg, spec, resume_hint)


def _start_manifest(d: Path, spec: StudySpec, chunk: int, resume: bool) -> dict:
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


def _verified_parts(d: Path, spec: StudySpec, m: dict) -> set[int]:
    """The chunks whose parts the manifest lists with the expected run range and a matching SHA-256; every
    other listed part is dropped from ``m`` and recomputed, saying why."""
    chunk = m["chunk_size"]
    n_chunks = -(-spec.runs // chunk)
    good, dropped = set(), []
    expected = {store.part_path(d, c).name: c for c in range(n_chunks)}
    for name, e in list(m["parts"].items()):
        c = expected.get(name)
        runs = _chunk_runs(c, chunk, spec.runs) if c is not None else None
        if runs is None or (e["first"], e["stop"], e["rows"]) != (int(runs[0]), int(runs[-1]) + 1, len(runs)):
            why = f"{name} is not a part of this study's chunking"
        else:
            why = manifest.mismatch(store.part_path(d, c), e["sha256"])
        if why:
            del m["parts"][name]
            dropped.append(why)
        else:
            good.add(c)
    for why in dropped:
        info(f"Study {spec.study}: {why}; recomputing it")
    unlisted = [p.name for p in store.part_files(d) if p.name not in m["parts"]]
    if unlisted and m["parts"]:
        info(f"Study {spec.study}: {len(unlisted)} part file(s) not in its manifest (a run killed as it wrote "
             f"them, or copied in): {', '.join(sorted(unlisted)[:3])}; recomputing them")
    return good


def _read_verified_part(d: Path, c: int, spec: StudySpec, m: dict) -> pd.DataFrame:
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


def _run_locked(cfg: DictConfig, spec: StudySpec, resume_hint: str) -> Path:
    from fipwc_cli.progress import progress_bar

    d = spec.directory
    ident = identity(cfg)
    if store.rename_legacy_parts(d):  # an older fipwc's part names: a `**/*.parquet` glob read them twice
        info(f"Study {spec.study}: its parts were renamed to part-*{store.PART_SUFFIX} (each run is now read once "
             f"by a **/*.parquet glob)")
    stored, why = stored_state(d, ident)
    resume = bool(cfg.mc.resume)
    if not cfg.mc.get("rerun", False):
        if stored is not None:
            # Safe to reuse: the folder is keyed by a hash of everything that changes a number, and
            # results.parquet matches the manifest written after it, so the study is complete.
            info(f"Reusing the stored study {spec.study} ({spec.runs} runs, complete): {d}; "
                 f"pass --rerun (mc.rerun=true) to recompute it")
            _refresh_summary(d, stored, int(cfg.mc.bootstrap))
            return d
        if why is not None:
            info(f"The stored study {spec.study} is not used: {why}; rebuilding it from its verified parts "
                 f"(any other part is recomputed)")
            resume = True
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    d.mkdir(parents=True, exist_ok=True)
    store.clean_temporaries(d)  # only this process writes the study (its lock): these are a dead run's
    m = _start_manifest(d, spec, int(cfg.mc.chunk_size), resume)
    (d / store.RESULTS).unlink(missing_ok=True)
    store.write_text(d / store.CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    store.write_json(d / store.IDENTITY, ident)
    done_chunks = _verified_parts(d, spec, m) if resume else set()
    manifest.save(d, m)
    chunk = m["chunk_size"]
    if chunk != int(cfg.mc.chunk_size):
        cfg = cfg.copy()
        OmegaConf.update(cfg, "mc.chunk_size", chunk, force_add=True)
    n_chunks = -(-spec.runs // chunk)
    todo = [c for c in range(n_chunks) if c not in done_chunks]
    steps = sc.sim.steps
    workers = min(int(cfg.mc.workers), len(todo)) if todo else 1
    with progress_bar(f"{spec.controller} / {spec.scenario}", total=spec.runs * steps,
                      enabled=bool(cfg.mc.progress)) as advance, _sigint_after_chunk() as sig:
        advance(sum(len(_chunk_runs(c, chunk, spec.runs)) for c in done_chunks) * steps)

        def stop() -> None:
            raise Interrupted(f"study {spec.study} stopped with {len(m['parts'])}/{n_chunks} chunks written; "
                              f"to continue, {resume_hint}")

        def record(c: int, entry: dict) -> None:
            m["parts"][store.part_path(d, c).name] = entry
            manifest.save(d, m)

        if workers <= 1:
            for c in todo:
                runs = _chunk_runs(c, chunk, spec.runs)
                res = rollout(ctrl, sc, spec.seed, runs, on_step=lambda k, n=len(runs): advance(n))
                record(c, _write_part(d, c, runs, batch_frame(res, spec, sc), spec))
                if sig["hit"] and c != todo[-1]:
                    stop()
        else:
            _run_parallel(cfg, todo, workers, chunk, spec, steps, advance, sig, stop, record)
    frames = [_read_verified_part(d, c, spec, m) for c in range(n_chunks)]
    df = pd.concat(frames, ignore_index=True)
    store.check_rows(df, d / store.RESULTS, spec.study, 0, spec.runs)  # runs 0..N-1, each exactly once
    # Summaries first, results, then the manifest naming them: a study is complete once all three match.
    _write_summary(d, m, df, int(cfg.mc.bootstrap))
    store.write_table(d / store.RESULTS, df, {manifest.META_STUDY: spec.study.encode(),
                                              manifest.META_FIRST: b"0", manifest.META_STOP: str(spec.runs).encode()})
    m["results"] = manifest.entry(d / store.RESULTS, len(df))
    manifest.save(d, m)
    return d


def _run_parallel(cfg, todo, workers, chunk, spec, steps, advance, sig, stop, record) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    threads = max(1, int(os.environ.get("FIPWC_THREADS", os.cpu_count() or 1)) // workers)
    cfg_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    # spawn, not fork: torch and numba keep thread pools that do not survive a fork.
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_die_with_parent,
                             initargs=(os.getpid(),)) as ex:
        pending = {ex.submit(_run_chunk, cfg_yaml, c, threads) for c in todo}
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                c, entry = f.result()
                record(c, entry)
                advance(len(_chunk_runs(c, chunk, spec.runs)) * steps)
            if sig["hit"] and pending:
                for f in pending:
                    f.cancel()
                for f in wait(pending).done:
                    if not f.cancelled() and f.exception() is None:
                        record(*f.result())
                stop()
