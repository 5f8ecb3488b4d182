"""From a policy's normalised action a ∈ [−1, 1] to the requested cart force, in one place.

* plain (``base: null``): ``u = a · F_max`` [N], as the Gymnasium env does;
* residual (``base`` a controller config, e.g. the tuned PD): ``u = base(x) + scale · a`` [N].
  The policy learns a bounded correction (±``scale`` newtons) on top of a classical law.

The caller saturates ``u`` at F_max in both cases (with ``sim.F_max = null`` it applies ``u`` as is).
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

    def build(self, plant, sim, reward):
        """The map as a function ``(x (N, 6), a (N,)) → u (N,)`` for this plant and sim.

        ``scale = None`` (models that record no bound) falls back to ``sim.F_max``, or to 20 N
        (:data:`~fipwc_cli.model.params.DEFAULT_ACTION_SCALE`) when ``sim.F_max`` is null (no limit).
        """
        scale = float(sim.action_scale if self.scale is None else self.scale)
        if self.base is None:
            return lambda x, a: a * scale
        from fipwc_cli.controllers import build

        base = build(dict(self.base), plant, sim, reward)
        return lambda x, a: base(x) + scale * a


def label(m: ActionMap) -> str:
    if m.base is None:
        return "a·F_max"
    return f"{m.base.get('label') or m.base.get('name')} + {m.scale:g} N·a"


def as_array(a) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=np.float64).reshape(-1), -1.0, 1.0)
