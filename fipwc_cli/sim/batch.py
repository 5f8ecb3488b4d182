"""The batch rollout engine: every run of a chunk advanced together as (N, 6) arrays.

It uses :func:`fipwc_cli.transition.transition` (the same step as the Gymnasium
env) and per-run random streams (:func:`fipwc_cli.disturbances.draw_runs`), so run
``i`` gives the same result whatever chunk it is in and whichever controller is
tested (common random numbers).

A run that diverges (any |xᵢ| > bound or non-finite) is frozen: its reward is
the sum up to that step plus the diverged reward of that step, ``steps`` counts
the diverging step, and its magnitude statistics cover the states *before* the
divergence (so no inf/NaN reaches a results file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fipwc_cli.controllers.base import Controller, saturate
from fipwc_cli.disturbances import OUDisturbance, Uncertainty, draw_runs
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.numerics import RAD2DEG
from fipwc_cli.transition import RewardSpec, transition


@dataclass(frozen=True)
class Scenario:
    """Everything that defines the plant and its environment, apart from the controller."""

    plant: PlantParams
    disturbance: OUDisturbance
    uncertainty: Uncertainty
    sim: SimParams
    reward: RewardSpec


VARIANTS = ("paper", "no_zdot")
"""Scenario variants a learner trains and is validated on: the configured disturbances, or the same with
the ż channel off (the paper's "no d_ż" rows)."""


def variant(sc: Scenario, name: str) -> Scenario:
    """``sc`` itself for ``paper``; ``sc`` with the ż disturbance switched off for ``no_zdot``."""
    import dataclasses

    if name == "paper":
        return sc
    if name == "no_zdot":
        d = sc.disturbance
        return dataclasses.replace(sc, disturbance=dataclasses.replace(d, zdot=dataclasses.replace(d.zdot,
                                                                                                 enabled=False)))
    raise ValueError(f"unknown scenario variant {name!r}; choose from {list(VARIANTS)}")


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
    trajectory: dict[str, np.ndarray] | None = None


def rollout(controller: Controller, sc: Scenario, seed: int, runs: np.ndarray, record: bool = False,
            on_step=None, draws: tuple[np.ndarray, np.ndarray] | None = None) -> BatchResult:
    """Simulate the given run indices of study ``seed`` under ``controller``.

    ``record=True`` keeps full trajectories: ``t`` (steps+1,), ``x`` (N, steps+1, 6),
    ``force`` (N, steps), ``disturbance`` (N, steps, 3), ``reward`` (N, steps), ``alive`` (N, steps).
    ``on_step(k)`` is called after each step (progress reporting). ``draws`` may pass the runs'
    standard normals ``(param_xi (N, 5), ou_xi (N, steps, 3))`` as :func:`draw_runs` returns them
    (a population search reuses one draw for every candidate).

    A controller with a ``reset(n)`` method (one that remembers earlier steps, such as a policy
    with ``delta`` or ``last_action`` inputs) is reset before the first step.
    """
    runs = np.asarray(runs, dtype=np.int64)
    n, steps, dt, spec = len(runs), sc.sim.steps, sc.sim.dt, sc.reward
    pxi, oxi = draw_runs(seed, runs, steps) if draws is None else draws
    oxi = np.ascontiguousarray(oxi.transpose(1, 0, 2))  # (steps, n, 3): each step's draws contiguous
    ou = sc.disturbance.coefficients(dt)
    p = sc.uncertainty.apply(sc.plant, pxi)
    x = np.zeros((n, 6))
    y = sc.disturbance.initial(n)
    alive = np.ones(n, dtype=bool)
    total = np.zeros(n)
    nsteps = np.zeros(n, dtype=np.int64)
    max_abs = np.zeros((n, 6))
    sumF2 = np.zeros(n)
    maxF = np.zeros(n)
    nsat = np.zeros(n, dtype=np.int64)
    if record:
        traj = {"x": np.zeros((n, steps + 1, 6)), "force": np.zeros((n, steps)),
                "disturbance": np.zeros((n, steps, 3)), "reward": np.zeros((n, steps)),
                "alive": np.zeros((n, steps), dtype=bool)}
    if hasattr(controller, "reset"):
        controller.reset(n)
    for k in range(steps):
        u = controller(x)
        F, sat = saturate(u, sc.sim.F_max)
        y = sc.disturbance.step(y, oxi[k], dt, ou)
        xn, r, div = transition(x, F, p, y, dt, spec)
        total += np.where(alive, r, 0.0)
        nsteps += alive
        sumF2 += np.where(alive, F * F, 0.0)
        maxF = np.where(alive, np.maximum(maxF, np.abs(F)), maxF)
        nsat += alive & sat
        ok = alive & ~div
        max_abs = np.where(ok[:, None], np.maximum(max_abs, np.abs(xn)), max_abs)
        if record:
            traj["force"][:, k] = np.where(alive, F, 0.0)
            traj["disturbance"][:, k] = y
            traj["reward"][:, k] = np.where(alive, r, 0.0)
            traj["alive"][:, k] = alive
        # Diverged runs keep their last good state so later arithmetic stays finite.
        x = np.where(ok[:, None], xn, x)
        alive = ok
        if record:
            traj["x"][:, k + 1] = x
        if on_step is not None:
            on_step(k)
        if not alive.any():
            if on_step is not None:
                for kk in range(k + 1, steps):
                    on_step(kk)
            break
    if record:
        traj["t"] = dt * np.arange(steps + 1)
    return BatchResult(
        runs=runs, params={nm: np.asarray(getattr(p, nm), dtype=float) for nm in UNCERTAIN},
        reward=total, steps=nsteps, diverged=~alive,
        max_abs_phi_deg=max_abs[:, 2] * RAD2DEG, max_abs_theta_deg=max_abs[:, 4] * RAD2DEG,
        max_abs_z=max_abs[:, 0], rms_force=np.sqrt(sumF2 / np.maximum(nsteps, 1)),
        max_abs_force=maxF, saturated_frac=nsat / np.maximum(nsteps, 1),
        trajectory=traj if record else None,
    )
