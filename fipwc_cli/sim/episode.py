"""Single-episode rollout with its full trajectory, as a tidy table (one row per time).

Uses the batch engine with one run, so there is no second copy of the loop.

Row convention: row 0 is the initial state at t = 0 (force, disturbance and
reward 0). Row k ≥ 1 is the state after step k at t = k·dt, with the force
applied during that step [N], the OU sample added at its end
(``d_zdot`` m/s, ``d_phidot``/``d_thetadot`` rad/s) and that step's reward.
A diverged run's table ends at its last finite state.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from fipwc_cli.sim.batch import BatchResult, rollout
from fipwc_cli.sim.scenario import Scenario

STATE_COLUMNS = ["z", "zdot", "phi", "phidot", "theta", "thetadot"]


def trajectory_frame(res: BatchResult, row: int, dt: float) -> pd.DataFrame:
    tr = res.trajectory
    assert tr is not None, "rollout(record=True) is required"
    n = int(res.steps[row]) - (1 if res.diverged[row] else 0)
    x = tr["x"][row, : n + 1]
    df = pd.DataFrame(x, columns=STATE_COLUMNS)
    df.insert(0, "t", dt * np.arange(n + 1))
    pad = np.zeros(1)
    df["force"] = np.concatenate([pad, tr["force"][row, :n]])
    for j, c in enumerate(("d_zdot", "d_phidot", "d_thetadot")):
        df[c] = np.concatenate([pad, tr["disturbance"][row, :n, j]])
    df["reward"] = np.concatenate([pad, tr["reward"][row, :n]])
    return df


def episode(controller, sc: Scenario, seed: int, run: int) -> tuple[pd.DataFrame, BatchResult]:
    """Run ``run`` of study ``seed`` with its trajectory: ``(table, one-run BatchResult)``."""
    res = rollout(controller, sc, seed, np.array([run]), record=True)
    return trajectory_frame(res, 0, sc.sim.dt), res
