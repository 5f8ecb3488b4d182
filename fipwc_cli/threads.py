"""Thread counts for jobs that share a machine (parallel sweeps must not oversubscribe the cores).

``threads`` in the config: ``null`` (auto) gives each job ``cores // parallel jobs`` threads, where
the number of parallel jobs is the joblib launcher's ``n_jobs`` (or 1); under submitit the job's
``cpus_per_task``, under Ray its task's ``ray.remote.num_cpus``; an integer sets it. It applies to torch
(policy forward passes and training, unless ``train.torch_threads`` says otherwise), to numba and to the
OpenMP pools (threadpoolctl); BLAS always gets one thread (see :func:`configure_threads`).
"""

from __future__ import annotations

import os

from omegaconf import DictConfig


def auto_threads(launcher: dict | None, cores: int | None = None) -> int:
    cores = cores or os.cpu_count() or 1
    launcher = launcher or {}
    n_jobs = launcher.get("n_jobs")
    if isinstance(n_jobs, int) and n_jobs != 0:
        n_jobs = cores if n_jobs < 0 else n_jobs
        return max(1, cores // n_jobs)
    cpus = launcher.get("cpus_per_task")
    if isinstance(cpus, int) and cpus > 0:
        return cpus
    cpus = ((launcher.get("ray") or {}).get("remote") or {}).get("num_cpus")  # hydra/launcher=ray_local
    if isinstance(cpus, int | float) and not isinstance(cpus, bool) and cpus >= 1:
        return int(cpus)
    return cores


def configure_threads(cfg: DictConfig, launcher: dict | None = None) -> int:
    """Set torch, numba and BLAS thread counts for this job; returns the count used."""
    n = cfg.get("threads")
    n = auto_threads(launcher) if n in (None, 0) else int(n)
    try:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):
        pass
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(n)
        # BLAS only ever sees small per-step products here (policy MLPs, ES populations): a second
        # thread made a 1024·64·64 product several times slower with the other core busy (docs/benchmarks.md).
        threadpool_limits(1, user_api="blas")
    except ImportError:
        pass
    import sys

    if "torch" in sys.modules or cfg.controller.get("name") == "policy":
        import torch

        torch.set_num_threads(n)
    os.environ["FIPWC_THREADS"] = str(n)
    return n


def spare_core() -> bool:
    """Whether a core is free for a second thread of this process right now.

    Linux: the number of runnable threads in ``/proc/loadavg`` (this one included) is below the core count.
    Elsewhere: the 1-minute load average is at least one below it. Thread pools whose regions are short gain
    nothing when their threads must wait for a busy core (see :mod:`fipwc_cli.kernel`).
    """
    cores = os.cpu_count() or 1
    try:
        with open("/proc/loadavg") as f:
            return int(f.read().split()[3].split("/")[0]) < cores
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.getloadavg()[0] <= cores - 1 + 0.5
    except OSError:  # not available on this platform: assume the cores are ours
        return True


PARALLEL_MIN_RUNS = 512
"""Batches at least this large may use numba's thread pool (``threads`` config); smaller ones run serially,
where a thread pool costs more than it saves (the env steps N = 1). Serial and parallel give the same bits."""


def use_thread_pool(n: int, per_step: bool = False) -> bool:
    """The one serial-or-parallel choice of the numba kernels, for a batch of ``n`` runs.

    Parallel when ``n ≥`` :data:`PARALLEL_MIN_RUNS` and numba has more than one thread; a kernel called once per
    step (``per_step``: one thread-pool region per call) also needs a core idle right now (:func:`spare_core`),
    since a region waits for its slowest thread.
    """
    import numba

    return n >= PARALLEL_MIN_RUNS and numba.get_num_threads() > 1 and (not per_step or spare_core())
