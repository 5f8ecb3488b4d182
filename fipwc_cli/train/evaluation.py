"""Periodic evaluation during training: the batch MC engine on the validation seed, shared by every learner.

``evaluations.csv`` has one row per evaluation (``timesteps,mean,median,std,diverged``; the first column
counts transitions for SB3 learners and generations for ES). ``eval_baselines.json`` holds zero force,
the configured classical controller and, for residual policies, the base law on the same runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from fipwc_cli.results.store import write_json

HEADER = "timesteps,mean,median,std,diverged"


def write_baselines(cfg: DictConfig, sc, d: Path) -> None:
    from fipwc_cli.controllers.linear import zero
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.study import controller_from_cfg
    from fipwc_cli.train.presets import action_map

    ctrls = [zero(), controller_from_cfg(cfg, sc)]
    amap = action_map(cfg)
    if amap.base is not None and amap.base.get("label") not in [c.name for c in ctrls]:
        from fipwc_cli.controllers import build

        ctrls.append(build(dict(amap.base), sc.plant, sc.sim, sc.reward))
    runs = np.arange(int(cfg.train.eval_runs))
    out = {}
    for ctrl in ctrls:
        r = rollout(ctrl, sc, int(cfg.train.eval_seed), runs).reward
        out[ctrl.name] = {"mean": float(r.mean()), "median": float(np.median(r))}
    write_json(d / "eval_baselines.json", out)


def append_evaluation(csv: Path, step: int, reward: np.ndarray, diverged: np.ndarray) -> tuple[float, float]:
    """Append one evaluation row; returns (mean, median)."""
    mean, med = float(reward.mean()), float(np.median(reward))
    new = not csv.exists()
    with csv.open("a") as f:
        if new:
            f.write(HEADER + "\n")
        f.write(f"{step},{mean:.6f},{med:.6f},{float(reward.std()):.6f},{int(diverged.sum())}\n")
    return mean, med


def best_so_far(csv: Path) -> float:
    if not csv.exists():
        return -np.inf
    import pandas as pd

    prev = pd.read_csv(csv)
    return float(prev["mean"].max()) if len(prev) else -np.inf
