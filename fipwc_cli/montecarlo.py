"""Monte Carlo studies: config → scenario + controller → chunked Parquet parts → summary.

A study is identified by a hash of everything that can change its numbers
(seed, runs, plant, disturbance, uncertainty, sim, controller, and the policy
file's content for ``controller=policy``). Its folder is
``<mc.studies_dir>/<controller>-<scenario>-<hash12>``, so re-running the same
config finds the same folder: ``--resume`` continues it, and ``compare`` reuses it.
Chunk size, worker count and resumption never change a number (common random
numbers keyed by (seed, run)).
"""

from __future__ import annotations

import hashlib
import json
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
from fipwc_cli.errors import Interrupted
from fipwc_cli.logs import info
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.results import store
from fipwc_cli.results.summary import study_summary, summary_markdown
from fipwc_cli.sim.batch import BatchResult, rollout
from fipwc_cli.sim.scenario import Scenario

IDENTITY_KEYS = ("seed", "plant", "disturbance", "uncertainty", "sim", "controller")


def _file_digest(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
        ident["controller"] = {**ident["controller"], "path": None, "sha256": _file_digest(str(f))}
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
    sid = f"{ctrl}-{scen}-{identity_hash(ident)}"
    return StudySpec(study=sid, controller=ctrl, scenario=scen, seed=int(cfg.seed), runs=int(cfg.mc.runs),
                     directory=Path(cfg.mc.studies_dir) / sid)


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
        "saturated_frac": res.saturated_frac,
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


def _run_chunk(cfg_yaml: str, c: int, threads: int) -> int:
    """Worker-process entry: simulate chunk ``c`` and write its part (the scenario and controller are
    built once per worker and cached)."""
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
    res = rollout(ctrl, sc, spec.seed, _chunk_runs(c, int(cfg.mc.chunk_size), spec.runs))
    store.write_table(store.part_path(spec.directory, c), batch_frame(res, spec, sc))
    return c


def _refresh_summary(d: Path, resamples: int) -> None:
    """Recompute a reused study's summary from its results when it was made with another ``mc.bootstrap``
    (the resample count changes only the CI, so it is not part of the identity)."""
    try:
        had = json.loads((d / store.SUMMARY_JSON).read_text()).get("bootstrap_resamples")
    except (OSError, ValueError):
        had = None
    if had == resamples:
        return
    summ = study_summary(store.read_results(d), resamples)
    store.write_json(d / store.SUMMARY_JSON, summ)
    store.write_text(d / store.SUMMARY_MD, summary_markdown(summ))
    info(f"  its summary was recomputed with mc.bootstrap={resamples} (it had {had or 'an unrecorded count'})")


def stored_complete(d: Path, ident: dict) -> bool:
    """A complete study of identity ``ident`` is stored in ``d`` (results and summary, same identity)."""
    f = d / store.IDENTITY
    if not ((d / store.RESULTS).is_file() and (d / store.SUMMARY_JSON).is_file() and f.is_file()):
        return False
    try:
        return json.loads(f.read_text()) == json.loads(json.dumps(ident))  # compare as stored (JSON types)
    except (OSError, ValueError):
        return False


def run_study(cfg: DictConfig, resume_hint: str = "rerun the same command with --resume") -> Path:
    """Run (or continue, with ``mc.resume``) the study ``cfg`` describes; returns its folder. A complete
    stored study of the same identity is reused (``mc.rerun`` recomputes it).

    Chunks are simulated in this process, or with ``mc.workers > 1`` in that many worker processes;
    either way each chunk's part file is written atomically and the numbers are identical.
    """
    from fipwc_cli.progress import progress_bar

    spec = spec_from_cfg(cfg)
    d = spec.directory
    if stored_complete(d, identity(cfg)) and not cfg.mc.get("rerun", False):
        # Safe to reuse: the folder is keyed by a hash of everything that changes a number, and
        # results.parquet (written last) is there, so the study is complete.
        info(f"Reusing the stored study {spec.study} ({spec.runs} runs, complete): {d}; "
             f"pass --rerun (mc.rerun=true) to recompute it")
        _refresh_summary(d, int(cfg.mc.bootstrap))
        return d
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    if not cfg.mc.resume and d.exists():
        # A fresh run replaces an earlier study of the same identity (say so: --resume would keep its parts).
        parts = list(d.glob(f"{store.PARTS}/*.parquet"))
        if parts and not (d / store.RESULTS).exists():
            info(f"Study {spec.study} has {len(parts)} chunk(s) stored from an unfinished run; starting over "
                 f"(--resume would continue from them)")
        for f in [*parts, d / store.RESULTS, d / store.SUMMARY_JSON, d / store.SUMMARY_MD]:
            f.unlink(missing_ok=True)
    d.mkdir(parents=True, exist_ok=True)
    store.clean_temporaries(d)
    store.write_text(d / store.CONFIG, OmegaConf.to_yaml(cfg, resolve=True))
    store.write_json(d / store.IDENTITY, identity(cfg))
    chunk = int(cfg.mc.chunk_size)
    n_chunks = -(-spec.runs // chunk)
    todo = [c for c in range(n_chunks) if not (cfg.mc.resume and store.part_path(d, c).exists())]
    steps = sc.sim.steps
    workers = min(int(cfg.mc.workers), len(todo)) if todo else 1
    with progress_bar(f"{spec.controller} / {spec.scenario}", total=spec.runs * steps,
                      enabled=bool(cfg.mc.progress)) as advance, _sigint_after_chunk() as sig:
        done = sorted(set(range(n_chunks)) - set(todo))
        advance(sum(len(_chunk_runs(c, chunk, spec.runs)) for c in done) * steps)

        def stop(c_done: int) -> None:
            raise Interrupted(f"study {spec.study} stopped with {c_done}/{n_chunks} chunks written; "
                                   f"to continue, {resume_hint}")

        if workers <= 1:
            for c in todo:
                runs = _chunk_runs(c, chunk, spec.runs)
                res = rollout(ctrl, sc, spec.seed, runs, on_step=lambda k, n=len(runs): advance(n))
                store.write_table(store.part_path(d, c), batch_frame(res, spec, sc))
                if sig["hit"] and c != todo[-1]:
                    stop(len(done) + todo.index(c) + 1)
        else:
            _run_parallel(cfg, todo, workers, chunk, spec, steps, advance, sig, stop)
    frames = [store.read_part(store.part_path(d, c)) for c in range(n_chunks)]
    df = pd.concat(frames, ignore_index=True)
    # Summaries first, results last: results.parquet under its name means the study is complete.
    summ = study_summary(df, int(cfg.mc.bootstrap))
    store.write_json(d / store.SUMMARY_JSON, summ)
    store.write_text(d / store.SUMMARY_MD, summary_markdown(summ))
    store.write_table(d / store.RESULTS, df)
    return d


def _run_parallel(cfg, todo, workers, chunk, spec, steps, advance, sig, stop) -> None:
    import multiprocessing as mp
    import os
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    threads = max(1, int(os.environ.get("FIPWC_THREADS", os.cpu_count() or 1)) // workers)
    cfg_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    # spawn, not fork: torch and numba keep thread pools that do not survive a fork.
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
        pending = {ex.submit(_run_chunk, cfg_yaml, c, threads) for c in todo}
        finished = 0
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                c = f.result()
                finished += 1
                advance(len(_chunk_runs(c, chunk, spec.runs)) * steps)
            if sig["hit"] and pending:
                for f in pending:
                    f.cancel()
                wait(pending)
                written = sum(store.part_path(spec.directory, c).exists() for c in range(-(-spec.runs // chunk)))
                stop(written)
