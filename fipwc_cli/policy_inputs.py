"""Policy inputs (``agent.features``): what a learned controller sees, computed in one place.

The training env (:mod:`fipwc_cli.train.vecenv`), the batch MC engine's policy controller and
``fipwc evaluate`` all call :func:`compute`, so a policy sees exactly the same numbers in
training and in evaluation. Every group is divided by a fixed, wide scale and is **never
clipped**: a saturating clip makes the networks see a constant in exactly the states where the
cost is lost (a fallen or spinning pendulum, a drifting cart).

| group         | columns                                             | scale (divided by)                 |
|---------------|-----------------------------------------------------|------------------------------------|
| ``state``     | z, ż, φ, φ̇, θ, θ̇  [m, m/s, rad, rad/s, rad, rad/s]   | 1, 1, π, 10, π, 10                 |
| ``angles``    | sin φ, cos φ, sin θ, cos θ (bounded, periodic)       | 1                                  |
| ``delta``     | x_k − x_{k−1}, the last step's state change          | 0.01, 0.1, 0.05, 0.5, 0.05, 0.5    |
| ``last_action``| a_{k−1}, the policy's own last normalised action     | 1                                  |
| ``time``      | k / steps, the time in the episode in [0, 1]         | 1                                  |

``delta`` carries the drifting ż disturbance: the OU sample is added to ż after every step, so
the jump of ż over one step is that sample plus the step's acceleration · dt. At the first step
``x_{−1} = x_0`` (so ``delta`` is 0) and ``a_{−1} = 0``. Non-finite states map to 0 in the
inputs (the run is ending anyway; the divergence rule scores it).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from fipwc_cli.errors import FeatureError

GROUPS: dict[str, tuple[float, ...]] = {
    "state": (1.0, 1.0, math.pi, 10.0, math.pi, 10.0),
    "angles": (1.0, 1.0, 1.0, 1.0),
    "delta": (0.01, 0.1, 0.05, 0.5, 0.05, 0.5),
    "last_action": (1.0,),
    "time": (1.0,),
}
"""Feature groups and the fixed scale of each column (documented in the module docstring)."""

RAW = ("raw",)
"""The legacy input: the state as the env observes it (``transition.observe``), no features."""


def check(names) -> tuple[str, ...]:
    """Validate a feature list; returns it as a tuple in the given order."""
    names = tuple(str(n) for n in names)
    if not names:
        raise FeatureError(f"agent.features must name at least one of {sorted(GROUPS)}")
    if names == RAW:
        return names
    bad = [n for n in names if n not in GROUPS]
    if bad:
        import difflib

        hint = difflib.get_close_matches(bad[0], list(GROUPS), n=1)
        raise FeatureError(f"unknown feature {bad[0]!r} in agent.features"
                           f"{f' (did you mean {hint[0]!r}?)' if hint else ''}; choose from {sorted(GROUPS)}")
    if len(set(names)) != len(names):
        raise FeatureError(f"agent.features lists a group twice: {list(names)}")
    return names


def dim(names) -> int:
    """Number of input columns of a feature list."""
    names = check(names)
    return 6 if names == RAW else sum(len(GROUPS[n]) for n in names)


CODES = {"state": 0, "angles": 1, "delta": 2, "last_action": 3, "time": 4}


@njit(cache=True)
def _inputs(x, xp, a, k, steps, codes, sstate, sdelta, out):  # pragma: no cover - jit
    """The inputs row by row in float64, rounded once to float32 (module docstring's table, in ``codes``' order).

    The same arithmetic as the numpy expression it replaced (tested bit for bit, sin and cos included): a
    dozen numpy passes per step cost a third of a policy study.
    """
    for i in range(x.shape[0]):
        c = 0
        v = np.empty(6)
        for j in range(6):
            v[j] = x[i, j] if np.isfinite(x[i, j]) else 0.0
        for g in codes:
            if g == 0:
                for j in range(6):
                    out[i, c + j] = np.float32(v[j] / sstate[j])
                c += 6
            elif g == 1:
                out[i, c] = np.float32(math.sin(v[2]))
                out[i, c + 1] = np.float32(math.cos(v[2]))
                out[i, c + 2] = np.float32(math.sin(v[4]))
                out[i, c + 3] = np.float32(math.cos(v[4]))
                c += 4
            elif g == 2:
                for j in range(6):
                    p = xp[i, j] if np.isfinite(xp[i, j]) else 0.0
                    out[i, c + j] = np.float32((v[j] - p) / sdelta[j])
                c += 6
            elif g == 3:
                out[i, c] = np.float32(a[i])
                c += 1
            else:
                out[i, c] = np.float32(np.float64(k[i]) / steps)
                c += 1


def compute(names, x: np.ndarray, x_prev: np.ndarray, a_prev: np.ndarray, k: int | np.ndarray,
            steps: int) -> np.ndarray:
    """Inputs (N, dim) float32 for states ``x`` (N, 6), previous states, last actions (N,) and step index k."""
    names = check(names)
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[0]
    if names == RAW:
        from fipwc_cli.transition import observe

        return observe(np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0), 1e9)
    out = np.empty((n, dim(names)), dtype=np.float32)
    xp = x if x_prev is None else np.ascontiguousarray(x_prev, dtype=np.float64)
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(a_prev, dtype=np.float64).reshape(-1), (n,)))
    kk = np.ascontiguousarray(np.broadcast_to(np.asarray(k, dtype=np.int64), (n,)))
    _inputs(x, xp, a, kk, float(steps), _codes(names), _SSTATE, _SDELTA, out)
    return out


@lru_cache(maxsize=16)
def _codes(names: tuple[str, ...]) -> np.ndarray:
    """The kernel's group codes for a feature list (built once per list: compute runs every step)."""
    codes = np.array([CODES[g] for g in names], dtype=np.int64)
    codes.flags.writeable = False
    return codes


_SSTATE = np.asarray(GROUPS["state"], dtype=np.float64)
_SDELTA = np.asarray(GROUPS["delta"], dtype=np.float64)


class History:
    """The per-run memory the features need: the previous state, the last action and the step index."""

    def __init__(self, names, steps: int) -> None:
        self.names = check(names)
        self.steps = int(steps)
        self.x_prev: np.ndarray | None = None
        self.a_prev: np.ndarray | None = None
        self.k = 0

    def reset(self, n: int) -> None:
        self.x_prev, self.a_prev, self.k = None, np.zeros(n), 0

    def inputs(self, x: np.ndarray) -> np.ndarray:
        """Features of the states ``x`` (N, 6) at the current step (call :meth:`record` after acting)."""
        if self.x_prev is None or self.x_prev.shape != x.shape:
            self.reset(x.shape[0])
            self.x_prev = np.array(x, dtype=np.float64)
        return compute(self.names, x, self.x_prev, self.a_prev, self.k, self.steps)

    def record(self, x: np.ndarray, a: np.ndarray) -> None:
        """Remember this step's state and normalised action for the next step's features."""
        self.x_prev = np.array(x, dtype=np.float64)
        self.a_prev = np.asarray(a, dtype=np.float64).reshape(-1)
        self.k += 1
