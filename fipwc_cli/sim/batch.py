"""The batch rollout engine: every run of a chunk advanced together as (N, 6) arrays.

It uses :func:`fipwc_cli.transition.step_scalar` (the same step as the Gymnasium
env) through the kernels of :mod:`fipwc_cli.kernel`, and per-run random streams
(:func:`fipwc_cli.disturbances.draw_runs`), so run ``i`` gives the same result whatever chunk it is
in and whichever controller is tested (common random numbers).

A run that diverges (any |xᵢ| > bound or non-finite) is frozen: its reward is
the sum up to that step plus the diverged reward of that step, ``steps`` counts
the diverging step, and its magnitude statistics cover the states *before* the
divergence (so no inf/NaN reaches a results file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fipwc_cli.controllers.base import Controller
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.numerics import RAD2DEG
from fipwc_cli.sim.scenario import Scenario


@dataclass
class BatchResult:
    """Per-run outcomes of a batch (arrays of shape (N,)), plus optional trajectories."""

    runs: np.ndarray
    params: dict[str, np.ndarray]
    reward: np.ndarray
    steps: np.ndarray
    diverged: np.ndarray
    max_abs_phi_deg: np.ndarray
    max_abs_theta_deg: np.ndarray
    max_abs_z: np.ndarray
    rms_force: np.ndarray
    max_abs_force: np.ndarray
    saturated_frac: np.ndarray
    solver_failures: np.ndarray
    solver_status: np.ndarray
    solver_iterations: np.ndarray
    solve_time_s: np.ndarray
    trajectory: dict[str, np.ndarray] | None = None


def rollout(controller: Controller, sc: Scenario, seed: int, runs: np.ndarray, record: bool = False,
            on_step=None, draws: tuple[np.ndarray, np.ndarray] | None = None, fused: bool | None = None
            ) -> BatchResult:
    """Simulate the given run indices of study ``seed`` under ``controller``.

    ``record=True`` keeps full trajectories: ``t`` (steps+1,), ``x`` (N, steps+1, 6),
    ``force`` (N, steps), ``disturbance`` (N, steps, 3), ``reward`` (N, steps), ``alive`` (N, steps).
    ``on_step(k)`` is called after each step (progress reporting; after the chunk's last step when the
    chunk runs in the fused kernel). ``draws`` may pass the runs' standard normals
    ``(param_xi (N, 5), ou_xi (N, steps, 3))`` as :func:`draw_runs` returns them (a population search
    reuses one draw for every candidate).

    The hooks of the controller contract (:mod:`fipwc_cli.controllers.base`) are called in its order:
    ``bind_plant(p)`` with the chunk's drawn plants, ``bind_disturbance(xi)`` with its OU normals; a linear law
    (``kernel_gains`` not None: zero, PD, LQR) runs the whole chunk in the fused kernel
    (:meth:`fipwc_cli.kernel.Chunk.run_linear`; ``fused=False`` forces the step-by-step path, the
    benchmark's baseline, with the same bits, tested); any other controller is
    ``reset(n)`` and then called once per step with the states (N, 6); ``run_stats()`` gives the per-run
    solver columns (:data:`SOLVER_STATS`).
    """
    from fipwc_cli.kernel import Chunk

    runs = np.asarray(runs, dtype=np.int64)
    steps, dt = sc.sim.steps, sc.sim.dt
    pxi, oxi = draw_runs(seed, runs, steps) if draws is None else draws
    p = sc.uncertainty.apply(sc.plant, pxi)
    controller.bind_plant(p)  # an oracle (controller=mpc_oracle) is given the chunk's drawn plants
    controller.bind_disturbance(oxi)  # and a clairvoyant one the chunk's OU normals (its future disturbances)
    ch = Chunk(sc, p, oxi)
    K = controller.kernel_gains
    if K is not None and not record and fused is not False:
        ch.run_linear(K)
        if on_step is not None:
            for k in range(steps):
                on_step(k)
        traj = None
    else:
        traj = _step_by_step(controller, ch, steps, record, on_step)
    if record:
        traj["t"] = dt * np.arange(steps + 1)
    nsteps = ch.nsteps
    return BatchResult(
        runs=runs, params={nm: np.asarray(getattr(p, nm), dtype=float) for nm in UNCERTAIN},
        reward=ch.total, steps=nsteps, diverged=~ch.alive,
        max_abs_phi_deg=ch.max_abs[:, 2] * RAD2DEG, max_abs_theta_deg=ch.max_abs[:, 4] * RAD2DEG,
        max_abs_z=ch.max_abs[:, 0].copy(), rms_force=np.sqrt(ch.sumF2 / np.maximum(nsteps, 1)),
        max_abs_force=ch.maxF, saturated_frac=ch.nsat / np.maximum(nsteps, 1),
        **solver_stats(controller, len(runs)),
        trajectory=traj,
    )


SOLVER_STATS = {"solver_failures": np.int64, "solver_status": np.int64, "solver_iterations": np.int64,
                "solve_time_s": np.float64}
"""The ``run_stats()`` entries that become results columns (:mod:`fipwc_cli.results.schema`), with their types."""


def solver_stats(controller, n: int) -> dict[str, np.ndarray]:
    """Per run, the solver columns of the chunk from the controller's ``run_stats()`` (failures handed to its
    fallback, IPOPT's status code, iterations, solve seconds); 0 for a controller that has none of them."""
    stats = controller.run_stats()
    return {k: np.asarray(stats.get(k, np.zeros(n)), dtype=t).reshape(n) for k, t in SOLVER_STATS.items()}


def _step_by_step(controller: Controller, ch, steps: int, record: bool, on_step) -> dict | None:
    """Call the controller on every run's state once per step, and advance the chunk by one kernel call;
    returns the trajectories when ``record`` (else None)."""
    n = ch.n
    traj = None
    if record:
        traj = {"x": np.zeros((n, steps + 1, 6)), "force": np.zeros((n, steps)),
                "disturbance": np.zeros((n, steps, 3)), "reward": np.zeros((n, steps)),
                "alive": np.zeros((n, steps), dtype=bool)}
    controller.reset(n)
    for k in range(steps):
        if record:
            traj["alive"][:, k] = ch.alive
        u = controller(ch.x.copy())  # the kernel updates ch.x in place; a controller may keep its input
        ch.advance(u, k)
        if record:
            traj["force"][:, k] = ch.F
            traj["disturbance"][:, k] = ch.y
            traj["reward"][:, k] = ch.r
            traj["x"][:, k + 1] = ch.x
        if on_step is not None:
            on_step(k)
        if not ch.alive.any():
            if on_step is not None:
                for kk in range(k + 1, steps):
                    on_step(kk)
            break
    return traj
