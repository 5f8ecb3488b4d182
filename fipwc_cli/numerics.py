"""Small numerical helpers whose results must not depend on the batch size."""

from __future__ import annotations

import numpy as np


def rowdot(x: np.ndarray, w) -> np.ndarray:
    """``Σ_j x[:, j] · w[..., j]`` with a fixed summation order, shape (N,); ``w`` (d,) or one row per run (N, d).

    ``x @ w`` goes through BLAS, whose blocking (and so its rounding) can change
    with N; this keeps run i bit-identical whatever chunk it is computed in.
    """
    w = np.asarray(w, dtype=float)
    out = x[:, 0] * w[..., 0]
    for j in range(1, w.shape[-1]):
        out = out + x[:, j] * w[..., j]
    return out


RAD2DEG = 180.0 / np.pi
