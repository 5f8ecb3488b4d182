"""Evaluate a population of controllers on the same runs in one batch (common random numbers).

Candidate j and run i make row ``j·R + i`` of one (P·R, 6) batch; every candidate meets the same R
plants and gust sequences, so differences between candidates are paired, and the per-run random
streams are drawn once per call, not once per candidate.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fipwc_cli.disturbances import draw_runs
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario


def evaluate(make: Callable[[np.ndarray], object], thetas: np.ndarray, scenarios: list[Scenario], seed: int,
             runs: np.ndarray) -> np.ndarray:
    """Episode rewards (P, S, R) of candidates ``thetas`` (P, d) on scenarios S and runs R.

    ``make(per_row_thetas)`` builds one batch controller from per-row parameters (P·R, d).
    """
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    runs = np.asarray(runs, dtype=np.int64)
    P, R = thetas.shape[0], len(runs)
    steps = scenarios[0].sim.steps
    pxi, oxi = draw_runs(seed, runs, steps)
    draws = (np.tile(pxi, (P, 1)), np.tile(oxi, (P, 1, 1)))
    ctrl = make(np.repeat(thetas, R, axis=0))
    out = np.empty((P, len(scenarios), R))
    for s, sc in enumerate(scenarios):
        res = rollout(ctrl, sc, seed, np.tile(runs, P), draws=draws)
        out[:, s] = res.reward.reshape(P, R)
    return out
