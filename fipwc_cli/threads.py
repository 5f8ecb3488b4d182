"""Thread counts for jobs that share a machine (parallel sweeps must not oversubscribe the cores).

``threads`` in the config: ``null`` (auto) gives each job ``cores // parallel jobs`` threads, where
the number of parallel jobs is the joblib launcher's ``n_jobs`` (or 1); under submitit the job's
``cpus_per_task``; an integer sets it. It applies to torch (policy forward passes and training,
unless ``train.torch_threads`` says otherwise), to numba, and to the BLAS pools (threadpoolctl).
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
    except ImportError:
        pass
    import sys

    if "torch" in sys.modules or cfg.controller.get("name") == "policy":
        import torch

        torch.set_num_threads(n)
    os.environ["FIPWC_THREADS"] = str(n)
    return n
