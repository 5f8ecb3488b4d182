"""Periodic evaluation during training: the batch MC engine on the validation seed, shared by every learner.

Each evaluation scores ``train.eval_runs`` runs of ``train.eval_seed`` in every scenario of
``agent.scenarios`` (the paper's, and d_ż off). ``evaluations.csv`` has one row per evaluation::

    timesteps,mean,median,std,diverged[,mean_<scenario>...][,median_<scenario>...]

(the first column counts transitions for SB3 learners and generations for ES; ``mean``, ``median`` and
``std`` pool the runs of all scenarios, so ``mean`` is the average of the scenario means, the
number checkpoints are selected on). ``eval_baselines.json`` holds zero force, the configured classical
controller and, for residual policies, the base law, on the same runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from fipwc_cli.results.store import write_json


def score(ctrl, cfg: DictConfig, sc) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Pooled rewards and divergence flags over the validation runs of every scenario, and each one's mean."""
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.sim.scenario import variant

    runs = np.arange(int(cfg.train.eval_runs))
    rewards, div, means = [], [], {}
    for name in cfg.agent.scenarios:
        res = rollout(ctrl, variant(sc, name), int(cfg.train.eval_seed), runs)
        rewards.append(res.reward)
        div.append(res.diverged)
        means[name] = float(res.reward.mean())
    return np.concatenate(rewards), np.concatenate(div), means


def write_baselines(cfg: DictConfig, sc, d: Path) -> None:
    from fipwc_cli.builders import action_map, controller_from_cfg
    from fipwc_cli.controllers.linear import zero

    ctrls = [zero(), controller_from_cfg(cfg, sc)]
    amap = action_map(cfg)
    if amap.base is not None and amap.base.get("label") not in [c.name for c in ctrls]:
        from fipwc_cli.controllers.registry import build

        ctrls.append(build(dict(amap.base), sc))
    out = {}
    for ctrl in ctrls:
        r, _, means = score(ctrl, cfg, sc)
        out[ctrl.name] = {"mean": float(r.mean()), "median": float(np.median(r)),
                          **{f"mean_{k}": v for k, v in means.items()}}
    write_json(d / "eval_baselines.json", out)


def append_evaluation(csv: Path, step: int, reward: np.ndarray, diverged: np.ndarray,
                      means: dict[str, float] | None = None) -> tuple[float, float]:
    """Append one evaluation row; returns (mean, median) of the pooled rewards.

    ``reward`` pools the scenarios of ``means`` in order, with equal runs each (as ``score`` returns them), so
    each scenario's median is its slice's. A file begun with fewer columns (before the per-scenario medians
    were recorded) keeps its header and gets the columns it has.
    """
    mean, med = float(reward.mean()), float(np.median(reward))
    means = means or {}
    parts = np.split(reward, len(means)) if means else []
    row = {"timesteps": str(step), "mean": f"{mean:.6f}", "median": f"{med:.6f}",
           "std": f"{float(reward.std()):.6f}", "diverged": str(int(diverged.sum())),
           **{f"mean_{k}": f"{v:.6f}" for k, v in means.items()},
           **{f"median_{k}": f"{float(np.median(p)):.6f}" for k, p in zip(means, parts, strict=True)}}
    new = not csv.exists() or not csv.stat().st_size
    if new:
        header = list(row)
    else:
        with csv.open() as f:
            header = f.readline().strip().split(",")
    with csv.open("a") as f:
        if new:
            f.write(",".join(header) + "\n")
        f.write(",".join(row.get(c, "") for c in header) + "\n")
    return mean, med


def best_so_far(csv: Path) -> float:
    if not csv.exists():
        return -np.inf
    import pandas as pd

    prev = pd.read_csv(csv)
    return float(prev["mean"].max()) if len(prev) else -np.inf
