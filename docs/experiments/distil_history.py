"""Does the planner's history, which its labels depend on, show in the run's own past? A fit test on stored rows.

distil_diag.py found the teacher's labels history-dependent: at the same state, a re-plan with and without the
previous plan differs by 4.5–5.9 N RMS in the first 3 s, and a teacher without that history (every re-plan fresh)
loses a third of the planner's gain. A Markov student cannot fit that; a student that sees its run's past might. This
script adds the past of the run to the inputs, taken from the stored rows themselves (rows are stored run after run,
step after step from k = 0, so row i − L of the same run is step k − L; before the run's start the first row is
repeated): the force applied L steps back (L = 1, 2, 3, 5, 8, 12, 17, 25, 35, 50), and φ, θ, φ̇, θ̇ L = 5, 10, 20, 40
steps back. Every value is one the student has when it runs (its own forces and measured states). L = 1 repeats
the last-force input the net already has (kept so the logged run can be repeated as it was). It trains
distil_diag's e1 net on rounds 0-2 with the same held-out runs and prints the same table, with and without the past.

    python docs/experiments/distil_history.py OUT [--layers 2 --width 256 --epochs 40]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import distil_diag

FORCE_LAGS = (1, 2, 3, 5, 8, 12, 17, 25, 35, 50)
STATE_LAGS = (5, 10, 20, 40)
FPREV, ANGLES = 18, (2, 4, 3, 5)  # columns of distil_ce.Distil.features: the last force; φ, θ, φ̇, θ̇


def with_past(F: np.ndarray) -> np.ndarray:
    """``F`` with the past columns (module docstring)."""
    k = np.rint(F[:, 17] * 1000).astype(np.int64)
    start = np.maximum.accumulate(np.where(k == 0, np.arange(len(F)), 0))  # each row's run's first row
    i = np.arange(len(F))
    cols = [F[np.maximum(i - (L - 1), start), FPREV] for L in FORCE_LAGS]  # row i's FPREV is the force 1 step back
    cols += [F[np.maximum(i - L, start)][:, list(ANGLES)] for L in STATE_LAGS]
    return np.column_stack([F] + [c if c.ndim == 2 else c[:, None] for c in cols]).astype(np.float32)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--epochs", type=int, default=40)
    a = ap.parse_args()
    distil_diag.e1(a.out, a.layers, a.width, a.epochs, 1024, 1e-3, features=with_past)
