"""One chunk of a Monte Carlo study: its scenario and controller (built once per process), its rollout, its rows.

Every way a study is computed (in the study's process, in worker processes, in the shards of
:mod:`fipwc_cli.study_shards`, as Ray tasks in :mod:`fipwc_cli.study_ray`) simulates a chunk through
:func:`chunk_frame`, so the numbers cannot depend on where a chunk ran: common random numbers keyed by
(seed, run) give each run the same plant and disturbance path wherever it is computed.

Each chunk's compute time is measured as this process's CPU time (``time.process_time``: every thread of the
process, numba's and BLAS's included) and stored in the chunk's manifest entry (``cpu_s``); the study's summary
sums it over the parts (:mod:`fipwc_cli.study_finish`).
"""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.errors import StudyError
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.results import resume, store
from fipwc_cli.results.code_version import code_version
from fipwc_cli.results.identity import StudySpec
from fipwc_cli.sim.batch import BatchResult, rollout
from fipwc_cli.sim.scenario import Scenario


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
        "solver_status": res.solver_status, "solver_iterations": res.solver_iterations,
        "solve_time_s": res.solve_time_s,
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
    fails before Hydra makes a folder) and keep them for this process's next study of exactly this config,
    which takes them instead of building its own (for MPC: one CasADi build and trial solve, not two)."""
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    _PREPARED.clear()
    key = _config_key(cfg)
    if key is not None:
        _PREPARED[key] = (sc, ctrl)


def scenario_and_controller(cfg: DictConfig) -> tuple[Scenario, object]:
    """The prepared scenario and controller of ``cfg`` (taken: used once), else newly built ones."""
    got = _PREPARED.pop(_config_key(cfg), None) if _PREPARED else None
    if got is not None:
        return got
    sc = scenario_from_cfg(cfg)
    return sc, controller_from_cfg(cfg, sc)


def chunk_frame(ctrl, sc: Scenario, spec: StudySpec, runs: np.ndarray, on_step=None) -> tuple[pd.DataFrame, float]:
    """Simulate ``runs`` and return their rows and the CPU seconds it took (this process, all its threads)."""
    t0 = time.process_time()
    res = rollout(ctrl, sc, spec.seed, runs, on_step=on_step)
    df = batch_frame(res, spec, sc)
    return df, time.process_time() - t0


def write_chunk(d: Path, c: int, runs: np.ndarray, df: pd.DataFrame, spec: StudySpec, cpu_s: float) -> dict:
    """Write chunk ``c``'s part; returns its manifest entry, with its compute time."""
    entry = resume.write_part(d, c, runs, df, spec)
    entry["cpu_s"] = round(float(cpu_s), 3)
    return entry


# -- worker processes and remote tasks: a per-process cache of the built scenario and controller ---------------

_WORKER_CACHE: dict = {}


def _worker_state(cfg_yaml: str, threads: int) -> tuple[DictConfig, Scenario, object]:
    key = hash(cfg_yaml)
    if key not in _WORKER_CACHE:
        import numba
        import torch

        torch.set_num_threads(threads)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        cfg = OmegaConf.create(cfg_yaml)
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = (cfg, *scenario_and_controller(cfg))
    return _WORKER_CACHE[key]


def run_chunk(cfg_yaml: str, spec: StudySpec, c: int, threads: int) -> tuple[int, dict]:
    """Worker-process entry: simulate chunk ``c`` and write its part (the scenario and controller are
    built once per worker and cached); returns the chunk and its manifest entry."""
    cfg, sc, ctrl = _worker_state(cfg_yaml, threads)
    runs = resume.chunk_runs(c, int(cfg.mc.chunk_size), spec.runs)
    df, cpu_s = chunk_frame(ctrl, sc, spec, runs)
    return c, write_chunk(spec.directory, c, runs, df, spec, cpu_s)


def remote_chunk(cfg_yaml: str, spec: StudySpec, c: int, threads: int, code: str) -> tuple[int, pd.DataFrame, float]:
    """Remote-task entry (Ray): simulate chunk ``c`` and return its rows and CPU seconds; the driver writes the
    part, so the workers need no shared file system. ``code``: the driver's code version; a worker whose install
    differs refuses (the driver stamps the part with its own version, so a mismatch would pass unseen)."""
    if code != code_version():
        raise StudyError(f"a Ray worker on host {socket.gethostname()} runs other fipwc code than the driver "
                         f"(version {code_version()[:12]}, the driver's {code[:12]}); install the driver's fipwc on "
                         f"every node of the cluster")
    cfg, sc, ctrl = _worker_state(cfg_yaml, threads)
    runs = resume.chunk_runs(c, int(cfg.mc.chunk_size), spec.runs)
    df, cpu_s = chunk_frame(ctrl, sc, spec, runs)
    return c, df, cpu_s
