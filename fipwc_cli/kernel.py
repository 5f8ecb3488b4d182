r"""The batch engine's compiled kernels: a whole step per run, with its bookkeeping, in one place.

Per run and step k, with requested force u_k [N] (positive towards +z):

1. saturation: ``F_k = clip(u_k, −F_max, F_max)``, saturated when ``|u_k| ≥ F_max``
   (no limit: ``F_k = u_k``, never saturated);
2. the OU update of the three channels: ``y ← (a·y + c + s·ξ_k)·on`` (:func:`~fipwc_cli.disturbances.ou_update`);
3. :func:`fipwc_cli.transition.step_scalar`: RK4, ``+ y`` on the rates, the reward r_k and the divergence test;
4. the running statistics: Σ r, steps, Σ F², max |F|, saturated steps, and max |xᵢ| over the states
   *before* a divergence. A diverged run is frozen (its last good state is kept).

Two ways to drive it, with the same arithmetic in the same order, so they give the same bits:

* :func:`run_linear` advances a whole chunk through all its steps for a linear law ``u = −K x``
  (zero, PD, LQR; K may differ per run): one parallel region per chunk, each run's state in registers.
  That is what makes a 10,000-run study fast, and what keeps it fast when another process takes a core
  (a thread that loses its core delays one region per chunk, not one per step).
* :func:`advance` does one step of every run for any controller that the engine calls in Python
  (policies, the nonlinear law, populations), replacing a dozen numpy passes per step with one kernel.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from fipwc_cli.disturbances import ou_update
from fipwc_cli.threads import use_thread_pool
from fipwc_cli.transition import saturate_scalar, step_scalar


class Plants(NamedTuple):
    """Each run's uncertain parameters, (N,) arrays: k1, k2 [N/m], b1, b2, b3 [N·s/m]."""

    k1: np.ndarray
    k2: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    b3: np.ndarray


class Consts(NamedTuple):
    """What every step of every run shares: the plant constants ``pc`` (m_t, m_b, m_c, L, g, m_φ, dt:
    :func:`~fipwc_cli.model.dynamics.plant_constants`), the reward's state weights ``w`` (6,), force weight ``fw``,
    divergence bound and reward, and the force limit ``fmax`` [N] (``bounded`` False: none)."""

    pc: np.ndarray
    w: np.ndarray
    fw: float
    bound: float
    div_r: float
    fmax: float
    bounded: bool


class Stats(NamedTuple):
    """The running statistics of N runs (updated in place): Σ r, steps, max |xᵢ| (N, 6), Σ F², max |F|,
    saturated steps."""

    total: np.ndarray
    nsteps: np.ndarray
    max_abs: np.ndarray
    sumF2: np.ndarray
    maxF: np.ndarray
    nsat: np.ndarray


class StepOut(NamedTuple):
    """One step's outputs per run: applied force F [N], reward r, raw next state (N, 6)."""

    F: np.ndarray
    r: np.ndarray
    x_next: np.ndarray


@register_jitable
def _advance_one(u, x0, x1, x2, x3, x4, x5, y0, y1, y2, xi0, xi1, xi2, k1, k2, b1, b2, b3, ou, c):
    """Steps 1-3 of the module docstring for one run; returns ``(F, sat, y0, y1, y2, x⁺ (6), r, bad)``."""
    pc, w, fw, bound, div_r, fmax, bounded = c
    F = saturate_scalar(u, fmax, bounded)
    sat = bounded and abs(u) >= fmax
    # ou rows: a, c, s, on (OUDisturbance.coefficients), one column per channel.
    y0 = ou_update(ou[0, 0], ou[1, 0], ou[2, 0], ou[3, 0], y0, xi0)
    y1 = ou_update(ou[0, 1], ou[1, 1], ou[2, 1], ou[3, 1], y1, xi1)
    y2 = ou_update(ou[0, 2], ou[1, 2], ou[2, 2], ou[3, 2], y2, xi2)
    s0, s1, s2, s3, s4, s5, r, bad = step_scalar(x0, x1, x2, x3, x4, x5, F, k1, k2, b1, b2, b3, pc[0], pc[1], pc[2],
                                                 pc[3], pc[4], pc[5], pc[6], y0, y1, y2, w, fw, bound, div_r)
    return F, sat, y0, y1, y2, s0, s1, s2, s3, s4, s5, r, bad


@register_jitable  # a call, not inline="always": numba 0.68 drops writes to arrays unpacked from a tuple in inlined IR
def _linear_run(i, K, p, oxi, yinit, ou, c, st, diverged):
    """Run i of a chunk under ``u = −K[i]·x`` through all steps (the statistics written at the end)."""
    x0 = x1 = x2 = x3 = x4 = x5 = 0.0
    m0 = m1 = m2 = m3 = m4 = m5 = 0.0
    y0, y1, y2 = yinit[0], yinit[1], yinit[2]
    tot = 0.0
    f2 = 0.0
    fm = 0.0
    ns = 0
    nk = 0
    bad = False
    g0, g1, g2, g3, g4, g5 = K[i, 0], K[i, 1], K[i, 2], K[i, 3], K[i, 4], K[i, 5]
    oi = ou[i]
    k1, k2, b1, b2, b3 = p[0][i], p[1][i], p[2][i], p[3][i], p[4][i]
    for k in range(oxi.shape[1]):
        # −(Σ_j x_j K_j) summed left to right, as numerics.rowdot does for the numpy path.
        u = -(((((x0 * g0 + x1 * g1) + x2 * g2) + x3 * g3) + x4 * g4) + x5 * g5)
        F, sat, y0, y1, y2, s0, s1, s2, s3, s4, s5, r, bad = _advance_one(
            u, x0, x1, x2, x3, x4, x5, y0, y1, y2, oxi[i, k, 0], oxi[i, k, 1], oxi[i, k, 2], k1, k2, b1, b2, b3,
            oi, c)
        tot += r
        nk += 1
        f2 += F * F
        fm = max(fm, abs(F))
        ns += sat
        if bad:
            break
        m0, m1, m2 = max(m0, abs(s0)), max(m1, abs(s1)), max(m2, abs(s2))
        m3, m4, m5 = max(m3, abs(s3)), max(m4, abs(s4)), max(m5, abs(s5))
        x0, x1, x2, x3, x4, x5 = s0, s1, s2, s3, s4, s5
    total, nsteps, ma, sumF2, maxF, nsat = st
    total[i], nsteps[i], diverged[i], sumF2[i], maxF[i], nsat[i] = tot, nk, bad, f2, fm, ns
    ma[i, 0], ma[i, 1], ma[i, 2], ma[i, 3], ma[i, 4], ma[i, 5] = m0, m1, m2, m3, m4, m5


@njit(cache=True)
def _linear_serial(K, p, oxi, yinit, ou, c, st, diverged):  # pragma: no cover - jit
    """Every run of the chunk in turn (``p``, ``c``, ``st``: plain tuples in :class:`Plants`', :class:`Consts`' and
    `Stats`' order: see :class:`Chunk`'s ``__init__``)."""
    for i in range(K.shape[0]):
        _linear_run(i, K, p, oxi, yinit, ou, c, st, diverged)


@njit(cache=True, parallel=True)
def _linear_parallel(K, p, oxi, yinit, ou, c, st, diverged):  # pragma: no cover - jit; runs are independent
    for i in prange(K.shape[0]):
        _linear_run(i, K, p, oxi, yinit, ou, c, st, diverged)


@register_jitable  # a call, not inline="always" (see _linear_run)
def _step_run(i, u, x, y, oxi, k, alive, p, ou, c, st, out):
    """Step ``k[i]`` of run i in a batch (arrays updated in place). ``ou`` is (N, 4, 3): each run may have its
    own channel mask (the training envs mix scenarios). A frozen run still advances its OU state, as the numpy
    engine did, so recorded disturbances do not depend on when a run diverged. ``out.x_next[i]`` gets the raw
    next state even when it diverges (the Gymnasium env returns it), while ``x[i]`` keeps the last good one."""
    oi = ou[i]
    F, sat, y0, y1, y2, s0, s1, s2, s3, s4, s5, r, bad = _advance_one(
        u[i], x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], y[i, 0], y[i, 1], y[i, 2], oxi[i, k[i], 0],
        oxi[i, k[i], 1], oxi[i, k[i], 2], p[0][i], p[1][i], p[2][i], p[3][i], p[4][i], oi, c)
    y[i, 0], y[i, 1], y[i, 2] = y0, y1, y2
    F_out, r_out, xn = out
    if not alive[i]:
        F_out[i] = 0.0
        r_out[i] = 0.0
        return
    xn[i, 0], xn[i, 1], xn[i, 2], xn[i, 3], xn[i, 4], xn[i, 5] = s0, s1, s2, s3, s4, s5
    F_out[i] = F
    r_out[i] = r
    total, nsteps, ma, sumF2, maxF, nsat = st
    total[i] += r
    nsteps[i] += 1
    sumF2[i] += F * F
    maxF[i] = max(maxF[i], abs(F))
    nsat[i] += sat
    if bad:
        alive[i] = False
        return
    ma[i, 0], ma[i, 1], ma[i, 2] = max(ma[i, 0], abs(s0)), max(ma[i, 1], abs(s1)), max(ma[i, 2], abs(s2))
    ma[i, 3], ma[i, 4], ma[i, 5] = max(ma[i, 3], abs(s3)), max(ma[i, 4], abs(s4)), max(ma[i, 5], abs(s5))
    x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5] = s0, s1, s2, s3, s4, s5


@njit(cache=True)
def _step_serial(u, x, y, oxi, k, alive, p, ou, c, st, out):  # pragma: no cover - jit
    for i in range(x.shape[0]):
        _step_run(i, u, x, y, oxi, k, alive, p, ou, c, st, out)


@njit(cache=True, parallel=True)
def _step_parallel(u, x, y, oxi, k, alive, p, ou, c, st, out):  # pragma: no cover - jit
    for i in prange(x.shape[0]):
        _step_run(i, u, x, y, oxi, k, alive, p, ou, c, st, out)


class Chunk:
    """The state and running statistics of N runs, and the constants every kernel call needs.

    ``oxi`` (N, steps, 3) holds the runs' OU normals as :func:`~fipwc_cli.disturbances.draw_runs` returns
    them (each run's draws contiguous: the fused kernel reads them in order). ``ou`` (N, 4, 3) holds each run's
    OU coefficients (a, c, s, on: :meth:`~fipwc_cli.disturbances.OUDisturbance.coefficients`); every run gets
    the scenario's unless :meth:`set_rows` gives a run another scenario's (training envs mix scenarios).

    The Monte Carlo engine, the Gymnasium env (N = 1) and the training envs (N rows restarted run by run,
    :mod:`fipwc_cli.sim.episodes`) all step through this class: one saturation, one OU update, one
    transition and one bookkeeping for every path.
    """

    def __init__(self, sc, p, oxi: np.ndarray) -> None:
        from fipwc_cli.model.dynamics import plant_constants
        from fipwc_cli.model.integrators import per_run

        n = oxi.shape[0]
        self.n = n
        self.oxi = np.ascontiguousarray(oxi, dtype=np.float64)
        self.params = tuple(per_run(getattr(p, nm), n).copy() for nm in Plants._fields)  # Plants' order
        self.pc = plant_constants(p, sc.sim.dt)
        coef = np.ascontiguousarray(np.stack(sc.disturbance.coefficients(sc.sim.dt)), dtype=np.float64)
        self.ou = np.broadcast_to(coef, (n, 4, 3)).copy()
        self.yinit = np.ascontiguousarray(sc.disturbance.initial(1)[0])
        spec = sc.reward
        self.reward = (np.asarray(spec.weights, dtype=np.float64), float(spec.force_weight), float(spec.bound),
                       float(spec.diverged_reward))
        bounded = sc.sim.F_max is not None
        self.limit = (float(sc.sim.F_max) if bounded else math.inf, bounded)
        self.x = np.zeros((n, 6))
        self.y = np.broadcast_to(self.yinit, (n, 3)).copy()
        self.alive = np.ones(n, dtype=np.bool_)
        self.total = np.zeros(n)
        self.nsteps = np.zeros(n, dtype=np.int64)
        self.max_abs = np.zeros((n, 6))
        self.sumF2 = np.zeros(n)
        self.maxF = np.zeros(n)
        self.nsat = np.zeros(n, dtype=np.int64)
        self.F = np.zeros(n)
        self.r = np.zeros(n)
        self.x_next = np.zeros((n, 6))
        self._k = np.zeros(n, dtype=np.int64)
        self._step_kernel = None  # chosen at the first step, kept for the chunk
        # The kernels' tuples, built once (their arrays are only ever updated in place). Plain tuples in these
        # NamedTuples' order, and the per-run bodies are called, not inlined: numba 0.68 silently drops writes made
        # through a NamedTuple's arrays in a prange body, and writes to arrays unpacked from a tuple in
        # inline="always" code (tests/test_kernel.py and tests/test_batch.py catch both).
        self._c = tuple(Consts(self.pc, *self.reward, *self.limit))
        self._st = tuple(Stats(self.total, self.nsteps, self.max_abs, self.sumF2, self.maxF, self.nsat))
        self._out = tuple(StepOut(self.F, self.r, self.x_next))

    def set_rows(self, idx: np.ndarray, p, oxi: np.ndarray, ou: np.ndarray | None = None,
                 y: np.ndarray | None = None) -> None:
        """Start new runs in rows ``idx``: their plants (``p``'s uncertain parameters, one per row), OU normals
        (len(idx), steps, 3), optional OU coefficients (len(idx), 4, 3) and OU state (len(idx), 3); state at
        rest, statistics cleared."""
        for arr, nm in zip(self.params, ("k1", "k2", "b1", "b2", "b3"), strict=True):
            arr[idx] = getattr(p, nm)
        self.oxi[idx] = oxi
        if ou is not None:
            self.ou[idx] = ou
        self.y[idx] = self.yinit if y is None else y
        self.x[idx] = 0.0
        self.x_next[idx] = 0.0
        self.alive[idx] = True
        for arr in (self.total, self.nsteps, self.max_abs, self.sumF2, self.maxF, self.nsat):
            arr[idx] = 0

    def _parallel(self) -> bool:
        return use_thread_pool(self.n)

    def _parallel_steps(self) -> bool:
        """Per-step calls run in parallel only when a core is idle as the chunk starts: each call is a
        thread-pool region, and a region waits for its slowest thread, so with the other core busy a thousand
        regions per chunk cost more than they save (benchmarks/mc_throughput.py measures both)."""
        return use_thread_pool(self.n, per_step=True)

    def run_linear(self, K: np.ndarray) -> None:
        """All steps under ``u = −K x``; ``K`` (6,) for every run or (N, 6) per run."""
        K = np.ascontiguousarray(np.broadcast_to(np.asarray(K, dtype=np.float64), (self.n, 6)))
        diverged = np.zeros(self.n, dtype=np.bool_)
        kern = _linear_parallel if self._parallel() else _linear_serial
        kern(K, self.params, self.oxi, self.yinit, self.ou, self._c, self._st, diverged)
        self.alive = ~diverged

    def advance(self, u: np.ndarray, k) -> None:
        """One step of every run for requested forces ``u`` (N,) [N]: step ``k`` of each run's OU normals
        (an int for all runs, or (N,) per run); ``self.F``/``self.r`` get the step's applied force and reward
        (0 for runs that diverged earlier), ``self.x_next`` the raw next state of the runs that were alive."""
        u = np.ascontiguousarray(u, dtype=np.float64).reshape(self.n)
        if np.ndim(k) == 0:
            self._k.fill(int(k))
            kk = self._k
        else:
            kk = np.ascontiguousarray(k, dtype=np.int64)
        if self._step_kernel is None:
            self._step_kernel = _step_parallel if self._parallel_steps() else _step_serial
        self._step_kernel(u, self.x, self.y, self.oxi, kk, self.alive, self.params, self.ou, self._c, self._st,
                          self._out)


def transition(x: np.ndarray, F: np.ndarray | float, p, y: np.ndarray, dt: float, spec
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance (N, 6) states by one step with forces ``F`` and OU samples ``y`` (N, 3) already drawn; returns
    ``(x_next, reward (N,), diverged (N,))``, ``x_next`` raw (non-finite where a run diverged).

    The same per-step kernel as every engine, with the OU update made the identity on ``y``
    (``a = c = 0, s = on = 1``: ``y ← 0·y + 0 + 1·y`` is exact) and no force limit (``F`` is applied as is).
    A reference API for tests and for code that keeps its own state.
    """
    from types import SimpleNamespace

    from fipwc_cli.disturbances import OUDisturbance
    from fipwc_cli.model.params import SimParams

    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 6)
    n = x.shape[0]
    sc = SimpleNamespace(sim=SimParams(dt=float(dt), duration=float(dt), F_max=None), reward=spec,
                         disturbance=OUDisturbance())
    ch = Chunk(sc, p, np.ascontiguousarray(np.broadcast_to(y, (n, 3)), dtype=np.float64)[:, None, :])
    ch.ou[:] = np.array([[0.0] * 3, [0.0] * 3, [1.0] * 3, [1.0] * 3])
    ch.y[:] = 0.0
    ch.x[:] = x
    from fipwc_cli.model.integrators import per_run

    ch.advance(per_run(F, n), 0)
    return ch.x_next.copy(), ch.r.copy(), ~ch.alive
