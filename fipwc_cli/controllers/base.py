"""The controller contract: what every control law is, and every hook the engine calls on it.

A controller maps a batch of full states ``x`` (N, 6) = [z, ż, φ, φ̇, θ, θ̇] in [m, m/s, rad, rad/s, rad, rad/s]
to requested cart forces ``u`` (N,) [N], positive towards +z. The engine saturates them, in one place for
every path (:func:`fipwc_cli.transition.saturate_scalar`, in :mod:`fipwc_cli.kernel`):
``F = clip(u, −F_max, F_max)``, a step saturated when ``|u| ≥ F_max``; with no limit (``F_max = None``,
``sim=unbounded``) ``F = u``.

Every controller subclasses :class:`Controller`, whose hooks are no-ops, and overrides the ones it needs. The
engine (:func:`fipwc_cli.sim.batch.rollout`), the residual map (:class:`fipwc_cli.controllers.action.ResidualMap`),
ES and ``compare`` call the hooks unconditionally, never through ``hasattr``. A rollout of one chunk of N runs
calls, in order:

1. ``bind_plant(p)`` once, with the chunk's drawn plant (a :class:`~fipwc_cli.model.params.PlantParams` with (N,)
   arrays of k1, k2, b1, b2, b3), then ``bind_disturbance(xi)`` with the chunk's OU standard normals
   (N, steps, 3), from which ``sc.disturbance.paths(xi, dt)`` gives every sample the engine will add. Only an
   oracle may look at either (``plant: true``; the clairvoyant bound, which knows the whole disturbance path).
2. ``kernel_gains``: a gain array K (6,) or (N, 6) [N per state unit] means ``u = −K x`` and the chunk runs in the
   fused kernel; nothing else is then called. ``None`` (the default): the steps below.
3. ``reset(n)`` before the first step: fresh per-run state for n runs (a law with memory).
4. per step k = 0, 1, …: ``u = controller(x)`` with the states after step k−1's disturbance; the engine then
   applies ``saturate(u)``. A diverged run is frozen (its state repeats) and its force ignored.
5. ``run_stats()`` after the chunk: per-run counts as (N,) arrays; ``solver_failures``, ``solver_status`` (IPOPT's
   return code), ``solver_iterations`` and ``solve_time_s`` [s, wall clock] become the results columns of those
   names (0 when absent; :data:`fipwc_cli.sim.batch.SOLVER_STATS`).

A law used as the base of another one (a residual policy ``u = base(x) + scale·a``, an MPC's correction on a law)
is told what its caller really requested: ``applied(u)`` after its own call in the same step, with the requested
force (N,) [N] before saturation. A law that infers the plant or the disturbances from one-step residuals must
take this as its last force; a memoryless law ignores it.

A law that identifies the plant online sets :attr:`Controller.identifies` and reports ``estimates()``: parameter
name → (mean (N,), std (N,)) [SI]; with ``record = True`` before a rollout it keeps each step's estimates in
``history`` (``theta``, ``std``, ``yhat``: lists of (N, 5), (N, 5), (N, 3)) and lists its redesign steps in
``schedule``, for the report's estimates figure.
"""

from __future__ import annotations

import numpy as np

from fipwc_cli.transition import saturate  # noqa: F401  (the contract's saturation rule, re-exported)


class Hooks:
    """The hooks shared by controllers and the force maps that wrap them (module docstring), all no-ops."""

    kernel_gains: np.ndarray | None = None
    """A linear law's K for ``u = −K x`` (the fused kernel); None for any other law."""

    def bind_plant(self, p) -> None:
        """Receive the chunk's drawn plant before it starts; only an oracle uses it."""

    def bind_disturbance(self, xi: np.ndarray) -> None:
        """Receive the chunk's OU standard normals (N, steps, 3) before it starts; only a clairvoyant oracle uses
        them (the future of every run's disturbance)."""

    def reset(self, n: int) -> None:
        """Fresh per-run state for a chunk of ``n`` runs, before its first step."""

    def applied(self, u: np.ndarray) -> None:
        """Learn the force (N,) [N, requested, before saturation] that the caller really requested this step."""

    def run_stats(self) -> dict[str, np.ndarray]:
        """Per-run counts of the current chunk, name → (N,) array (the solver columns among them); {} for none."""
        return {}

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """An online identifier's estimates, parameter → (mean (N,), std (N,)) [SI]; {} for a law that has none."""
        return {}


class ForwardsHooks(Hooks):
    """Every hook (but ``kernel_gains``: a wrapper is never linear in x) passed on to :attr:`hook_target`, the
    law or force map this object wraps: a residual map forwards to its base law, a policy to its action map, so
    the law at the bottom sees the plant, the disturbance, the resets and the force really requested."""

    hook_target: Hooks

    def bind_plant(self, p) -> None:
        self.hook_target.bind_plant(p)

    def bind_disturbance(self, xi: np.ndarray) -> None:
        self.hook_target.bind_disturbance(xi)

    def reset(self, n: int) -> None:
        self.hook_target.reset(n)

    def applied(self, u: np.ndarray) -> None:
        self.hook_target.applied(u)

    def run_stats(self) -> dict[str, np.ndarray]:
        return self.hook_target.run_stats()

    def estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        return self.hook_target.estimates()


class Controller(Hooks):
    """A control law ``u = controller(x)``: states (N, 6) → requested forces (N,) [N] (module docstring)."""

    name: str = "controller"
    identifies: bool = False
    """True for a law that identifies the plant online (``estimates()``, ``record``, ``history``, ``schedule``)."""
    record: bool = False
    history: dict[str, list[np.ndarray]] | None = None
    schedule: tuple[int, ...] = ()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must define __call__(x) → u")


def has_memory(ctrl: Controller) -> bool:
    """Whether ``ctrl``'s class overrides :meth:`Hooks.reset` (it keeps per-run state between steps)."""
    return type(ctrl).reset is not Hooks.reset
