"""From a policy's normalised action a ∈ [−1, 1] to the requested cart force, in one place.

* plain (``base: null``): ``u = a · F_max`` [N], as the Gymnasium env does;
* residual (``base`` a controller config, e.g. the tuned PD): ``u = base(x) + scale · a`` [N].
  The policy learns a bounded correction (±``scale`` newtons) on top of a classical law.

The engine saturates ``u`` at F_max in both cases (with ``sim.F_max = null`` it applies ``u`` as is).
A plain policy's ``scale`` is the bound it trained with (recorded for newly trained policies), so it keeps
its own action bound under any ``sim.F_max``, none included. Old models record ``scale = None``: they use
the current ``sim.F_max``, or 20 N (``DEFAULT_ACTION_SCALE``) when ``sim.F_max`` is null. The action map
is saved with a policy (in its model file), so training, ``fipwc evaluate`` and ``compare`` apply exactly
the same map.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fipwc_cli.controllers.base import ForwardsHooks, Hooks
from fipwc_cli.transition import action_to_force


@dataclass(frozen=True)
class ActionMap:
    """``u(x, a)``; ``base`` is a controller config dict (``{"name": "pd", "gains": {...}}``) or None."""

    base: dict[str, Any] | None = None
    scale: float | None = None  # N per unit action; None: sim.F_max, or 20 N when sim.F_max is null

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base, "scale": self.scale}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ActionMap:
        d = d or {}
        return cls(base=d.get("base"), scale=None if d.get("scale") is None else float(d["scale"]))

    def function(self, sim, base=None):
        """The map as a function ``(x (N, 6), a (N,)) → u (N,)`` [N] under ``sim``.

        ``base`` is the residual's base law, already built (``None`` for a plain map). A plain map is
        ``u = a · scale``, with ``a`` not clipped (the engine saturates ``u`` at ``F_max``; with no limit
        ``a = 3`` gives ``3 · scale``, as the env does). A residual's correction is bounded:
        ``u = base(x) + scale · clip(a, −1, 1)``. ``scale = None`` (models that record no bound) falls back to
        ``sim.action_scale``: ``sim.F_max``, or 20 N when ``sim.F_max`` is null (no limit).
        """
        scale = float(sim.action_scale if self.scale is None else self.scale)
        if self.base is None:
            return PlainMap(scale)
        if base is None:
            raise ValueError("a residual action map needs its base law: pass base=the built controller")
        return ResidualMap(base, scale)


class PlainMap(Hooks):
    """``u = a · scale`` [N] (:func:`~fipwc_cli.sim.episodes.action_to_force`, the env's rule); no base, no hooks."""

    def __init__(self, scale: float) -> None:
        self.scale = float(scale)

    def __call__(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        return action_to_force(a, self.scale)


class ResidualMap(ForwardsHooks):
    """``u = base(x) + scale · clip(a, −1, 1)`` [N], forwarding every hook of the controller contract
    (:mod:`fipwc_cli.controllers.base`) to its base law: a policy on a law with memory (the adaptive filter, an
    MPC's plans) has that memory, reset with every chunk of runs, bound to an oracle's plant, counted in
    ``run_stats``, and told the force really requested after every call."""

    def __init__(self, base, scale: float) -> None:
        self.base, self.scale = base, float(scale)
        self.hook_target = base

    def __call__(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        u = self.base(x) + self.scale * np.clip(a, -1.0, 1.0)
        self.base.applied(u)  # a base that infers the plant from residuals must know the force really requested
        return u


def label(m: ActionMap) -> str:
    if m.base is None:
        return "a·F_max"
    return f"{m.base.get('label') or m.base.get('name')} + {m.scale:g} N·a"
