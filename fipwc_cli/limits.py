"""Upper bounds on the integers that become a seed, a run index or an array size, checked before any work.

A seed and a run index are stored as int64 (the results schema) and key the run's stream
(``SeedSequence([seed, run])``), so both lie in [0, 2⁶³ − 1]. A count of runs or envs sizes arrays: a study
holds its results table in memory when it is assembled (about :data:`BYTES_PER_RESULT_ROW` a run), and a chunk
of runs holds its OU normals (``chunk · steps · 3`` float64) in every worker. Each bound is a quarter of this
machine's physical memory, so a refused value is one that could not have finished here.
"""

from __future__ import annotations

import os

from omegaconf import DictConfig

from fipwc_cli.errors import ConfigError

INT64_MAX = 2**63 - 1
BYTES_PER_RESULT_ROW = 512
"""A results row in memory (about 40 columns of 8 bytes, with pandas' overhead)."""
BYTES_PER_RUN_STEP = 3 * 8
"""A run's OU normals for one step (three float64 channels)."""


def memory_bytes() -> int:
    """This machine's physical memory [bytes] (8 GiB where the platform does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return 8 * 2**30


def _integer(v, key: str, lo: int, hi: int, example: str, hint: str = "") -> None:
    if isinstance(v, bool) or not isinstance(v, int):
        return  # the schema's own type check reports it
    if v > hi:  # below lo: the command's own check says so, in its own words
        raise ConfigError(f"{key} must be an integer in [{lo}, {hi:,}], got {v}{hint}; pass e.g. {example}")


def _get(cfg: DictConfig, path: str):
    node = cfg
    for part in path.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            return None
        node = node[part]
    return node


def max_study_runs(mem: int | None = None) -> int:
    """The most runs one study may hold here: a quarter of the memory over :data:`BYTES_PER_RESULT_ROW`."""
    return (memory_bytes() if mem is None else mem) // 4 // BYTES_PER_RESULT_ROW


def check_limits(cfg: DictConfig) -> None:
    """Range-check every seed, run index and array size of ``cfg`` (module docstring); one line each."""
    for key, example in (("seed", "--seed 0"), ("tune.seed", "--seed 1000"),
                         ("train.eval_seed", "train.eval_seed=10000")):
        _integer(_get(cfg, key), key, 0, INT64_MAX, example)
    _integer(_get(cfg, "simulate.run"), "simulate.run", 0, INT64_MAX, "--run 0")
    mem = memory_bytes()
    runs = _get(cfg, "mc.runs")
    cap = max_study_runs(mem)
    gib = f"{mem / 2**30:.0f} GiB"
    _integer(runs, "mc.runs", 1, cap, "--runs 10000",
             f" (a study's results table holds about {BYTES_PER_RESULT_ROW} B a run in memory; {gib} here allows "
             f"{cap:,} runs: run a larger study as several studies with different --seed)")
    steps = _steps(cfg)
    if steps * BYTES_PER_RUN_STEP > mem // 4:
        shown = f"{steps:,}" if steps < 10**15 else f"{float(steps):.3g}"  # not a 300-digit integer (sim.dt=1e-300)
        raise ConfigError(f"sim.duration / sim.dt gives {shown} steps per episode, more than {gib} here can hold "
                          f"for one run; pass e.g. sim.duration=10 sim.dt=0.01")
    for key, example in (("mc.chunk_size", "--chunk-size 1000"), ("train.n_envs", "--n-envs 64"),
                         ("train.eval_runs", "train.eval_runs=200"), ("tune.runs", "--runs 200"),
                         ("agent.es.runs", "agent.es.runs=100")):
        hi = max(1, mem // 4 // (BYTES_PER_RUN_STEP * max(steps, 1)))
        _integer(_get(cfg, key), key, 1, hi, example,
                 f" ({key} runs of {steps:,} steps hold {BYTES_PER_RUN_STEP} B a run-step in memory; {gib} here "
                 f"allows {hi:,})")


def _steps(cfg: DictConfig) -> int:
    sim = _get(cfg, "sim")
    try:
        return max(1, round(float(sim.duration) / float(sim.dt)))
    except (AttributeError, TypeError, ValueError, ZeroDivisionError, OverflowError):
        return 1
