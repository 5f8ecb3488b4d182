r"""Episodes over the engine's chunk: N rows, each running one episode after another.

This is what the Gymnasium env (N = 1), the Gymnasium vector env and SB3's training ``VecEnv`` are views of.
Each simulation step goes through :meth:`fipwc_cli.kernel.Chunk.advance`, the same kernel as
``fipwc mc``'s per-step path, so every env follows the same decision step:

1. force: ``u = a · action_scale`` [N] for a normalised action ``a`` (or a residual map's ``u``), then
   ``F = clip(u, ±F_max)`` (no limit: ``F = u``), saturated when ``|u| ≥ F_max``;
2. the OU update of the three channels, then RK4, ``+ y`` on the rates, the reward, the divergence test
   (:func:`fipwc_cli.transition.step_scalar`).

Row ``j``'s ``e``-th episode replays run ``e·N + j`` of the stream seed ``stream_seed`` (plant draw and OU
gusts as ``fipwc/FIPWC-v0`` with ``reset(seed=stream_seed, options={"run": e·N + j})``). With several
``variants`` (``paper``, ``no_zdot``) row ``j`` runs ``variants[j % len(variants)]``.
"""

from __future__ import annotations

import numpy as np

from fipwc_cli.disturbances import draw_runs
from fipwc_cli.kernel import Chunk
from fipwc_cli.sim.scenario import Scenario, variant


class Episodes:
    """N rows of episodes stepped together (module docstring)."""

    def __init__(self, sc: Scenario, n: int, stream_seed: int, variants=("paper",)) -> None:
        if int(n) < 1:
            raise ValueError(f"the number of envs must be a positive integer, got {n}")
        n = int(n)
        self.sc = sc
        self.n = n
        self.steps = sc.sim.steps
        self.stream_seed = int(stream_seed)
        self.variants = tuple(variants)
        scen = [variant(sc, self.variants[j % len(self.variants)]) for j in range(n)]
        self._ou = np.stack([np.stack(s.disturbance.coefficients(sc.sim.dt)) for s in scen])
        self._y0 = np.stack([s.disturbance.initial(1)[0] for s in scen])
        self.ch = Chunk(sc, sc.plant, np.zeros((n, self.steps, 3)))
        self.ch.ou[:] = self._ou
        self.episode = np.zeros(n, dtype=np.int64)  # episodes started per row
        self.k = np.zeros(n, dtype=np.int64)  # steps taken in the current episode
        self.pxi = np.zeros((n, 5))  # the rows' parameter normals

    def run_of(self, j: int, e: int) -> int:
        """The stream run index of row j's e-th episode."""
        return e * self.n + j

    def start(self, idx: np.ndarray) -> None:
        """Start the next episode of rows ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        runs = np.array([self.run_of(int(j), int(self.episode[j])) for j in idx], dtype=np.int64)
        pxi, oxi = draw_runs(self.stream_seed, runs, self.steps)
        p = self.sc.uncertainty.apply(self.sc.plant, pxi)
        self.ch.set_rows(idx, p, oxi, self._ou[idx], self._y0[idx])
        self.pxi[idx] = pxi
        self.episode[idx] += 1
        self.k[idx] = 0

    @property
    def params(self):
        """The rows' current plants (a :class:`~fipwc_cli.model.params.PlantParams` with (N,) parameters)."""
        return self.sc.uncertainty.apply(self.sc.plant, self.pxi)

    def step(self, u: np.ndarray, running: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One simulation step of the rows where ``running``; returns ``(reward (N,), diverged (N,))``: the step's
        paper reward (0 where not running) and the rows that diverged at this step. Rows not running keep
        their state (their OU state still advances, as in the engine)."""
        ch = self.ch
        ch.alive[:] = running
        ch.advance(u, np.minimum(self.k, self.steps - 1))
        diverged = running & ~ch.alive
        self.k += running
        return ch.r.copy(), diverged

    @property
    def x(self) -> np.ndarray:
        """The rows' states (N, 6) (a diverged row keeps its last good state)."""
        return self.ch.x

    @property
    def y(self) -> np.ndarray:
        """The rows' OU states (N, 3) [m/s, rad/s, rad/s], after the last step's update."""
        return self.ch.y
