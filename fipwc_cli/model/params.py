"""Physical parameters of the flexible inverted pendulum on a cart (FIPWC).

Values are the paper's appendix (Table "Simulation Parameter Values"), SI units.
The five uncertain parameters ``k1, k2, b1, b2, b3`` may be floats (one plant) or
arrays of shape (N,) (a batch of N plants, one per Monte Carlo run); every
numeric routine in :mod:`fipwc_cli.model` broadcasts over them.

Derived quantities (``l``, total mass, ...) are properties computed from the
stored fields, never stored themselves, so they cannot go stale.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

ArrayLike = float | np.ndarray

UNCERTAIN = ("k1", "k2", "b1", "b2", "b3")
"""Names of the parameters drawn per run (the paper's parametric uncertainty)."""


# The sizes a configured plant may have [SI]: inside them every product the dynamics form (m·L², k·L², the mass
# matrix's determinant, of order (m L²)³) stays a normal float64, so a model built from them is finite. Outside
# them (plant.k1=1e308, plant.L=1e-300) the linear model overflows to inf or divides by zero, which used to crash
# mid-study with a traceback. The per-run draws around a configured value are not held to these sizes.
PHYSICAL_SIZE = {"m_t": (1e-6, 1e6), "m_b": (1e-6, 1e6), "m_c": (1e-6, 1e6), "L": (1e-6, 1e6), "g": (1e-6, 1e6),
                 "k1": (0.0, 1e9), "k2": (0.0, 1e9), "b1": (0.0, 1e9), "b2": (0.0, 1e9), "b3": (0.0, 1e9)}


def check_physical_size(plant: PlantParams) -> None:
    """Raise ``ValueError`` naming the first configured field outside :data:`PHYSICAL_SIZE` and the fix."""
    for name, (lo, hi) in PHYSICAL_SIZE.items():
        v = np.asarray(getattr(plant, name), dtype=float).reshape(-1)
        out = (v < lo) | (v > hi)
        if out.any():
            unit = _UNITS[name[0] if name[0] in "mkb" else name]
            raise ValueError(f"plant.{name}={v[out][0]:g} is outside the sizes this model computes finitely "
                             f"({lo:g} to {hi:g} {unit}); set plant.{name} within them")


_UNITS = {"m": "kg", "k": "N/m", "b": "N·s/m", "L": "m", "g": "m/s²"}


def _check_positive(name: str, value: Any, *, allow_zero: bool = False) -> None:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}; set plant.{name} to a finite number")
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        sign = "non-negative" if allow_zero else "positive"
        shown = value if arr.ndim == 0 else arr[bad][0]
        raise ValueError(f"{name} must be {sign}, got {shown!r}; set plant.{name} to a {sign} number")


@dataclass(frozen=True)
class PlantParams:
    """FIPWC plant constants.

    Attributes:
        m_t: pendulum tip mass [kg].
        m_b: pendulum beam mass [kg].
        m_c: cart mass [kg].
        L: pendulum length [m]; the beam's centre of mass sits at ``l = L/2``.
        k1: tip spring stiffness [N/m] (acts as a torque ``k1 L² sinθ cosθ``).
        k2: beam (midpoint) spring stiffness [N/m] (torque ``k2 l² sinφ cosφ``).
        b1: tip damping [N·s/m] (Rayleigh, on the tip's absolute velocity).
        b2: beam damping [N·s/m] (Rayleigh, on the beam centre's absolute velocity).
        b3: cart friction damping [N·s/m].
        g: gravitational acceleration [m/s²].
        tip_phi_gravity: if True, add the tip's ``m_t g l (1 - cos φ)`` potential
            term that the paper's Lagrangian omits (docs/architecture.md); default False
            (the paper as printed).
    """

    m_t: float = 0.019  # kg
    m_b: float = 0.0215  # kg
    m_c: float = 0.18  # kg
    L: float = 0.32  # m
    k1: ArrayLike = 2.0  # N/m
    k2: ArrayLike = 8.0  # N/m
    b1: ArrayLike = 0.001  # N·s/m
    b2: ArrayLike = 0.001  # N·s/m
    b3: ArrayLike = 12.0  # N·s/m
    g: float = 9.81  # m/s²
    tip_phi_gravity: bool = False

    def __post_init__(self) -> None:
        for name in ("m_t", "m_b", "m_c", "L", "g"):
            _check_positive(name, getattr(self, name))
        for name in UNCERTAIN:
            # Zero stiffness/damping is a legal (if odd) plant; negative is not.
            _check_positive(name, getattr(self, name), allow_zero=True)

    # ---- derived quantities (never stored) ----
    @property
    def l(self) -> float:  # noqa: E743 - the paper's symbol
        """Beam centre-of-mass distance from the pivot, ``l = L/2`` [m]."""
        return 0.5 * self.L

    @property
    def total_mass(self) -> float:
        """``m_c + m_b + m_t`` [kg]."""
        return self.m_c + self.m_b + self.m_t

    @property
    def batch_size(self) -> int | None:
        """N if any uncertain parameter is an array of shape (N,), else None."""
        sizes = {np.shape(getattr(self, n)) for n in UNCERTAIN} - {()}
        if not sizes:
            return None
        if len(sizes) > 1:
            raise ValueError(f"uncertain parameters have mismatched shapes {sorted(sizes)}")
        (shape,) = sizes
        return int(shape[0])

    def open_loop_stable_springs(self) -> np.ndarray:
        """Static test: do the springs beat gravity at the upright equilibrium?

        True where ``k1 L² > m_t g L`` and ``k2 l² > m_φ g l`` (with ``m_φ`` =
        ``m_b`` or ``m_b + m_t`` when ``tip_phi_gravity``). This is the
        potential-energy (stiffness) condition only; damping is checked by
        :func:`fipwc_cli.model.linearize.open_loop_stable`.
        """
        m_phi = self.m_b + (self.m_t if self.tip_phi_gravity else 0.0)
        a = np.asarray(self.k1) * self.L**2 > self.m_t * self.g * self.L
        b = np.asarray(self.k2) * self.l**2 > m_phi * self.g * self.l
        return a & b

    def replace(self, **changes: Any) -> PlantParams:
        """A copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def run(self, i: int) -> PlantParams:
        """The single plant of run ``i`` of a batch (scalars for the uncertain fields)."""
        return self.replace(**{n: float(np.asarray(getattr(self, n)).reshape(-1)[i]) for n in UNCERTAIN
                               if np.ndim(getattr(self, n)) > 0})

    def nominal_of(self, name: str) -> float:
        """Scalar value of field ``name``; raises if it is batched."""
        v = getattr(self, name)
        if np.ndim(v) != 0:
            raise ValueError(f"{name} is batched; take .run(i) first")
        return float(v)


DEFAULT_ACTION_SCALE = 20.0
"""Newtons per unit normalised action when there is no force limit (``F_max = None``): the Gymnasium
env's ``F = a · 20 N`` and the fallback of a trained policy whose model records no bound (old models).
It is the project's default limit, so such a policy commands exactly the forces it was trained with."""


@dataclass(frozen=True)
class SimParams:
    """Time discretisation and actuator limit.

    Attributes:
        dt: integration and control step [s] (paper: 0.01).
        duration: episode length [s] (paper: 10 s, i.e. 1000 steps).
        F_max: actuator force limit [N], applied to every controller alike: ``F = clip(u, −F_max, F_max)``.
            ``None`` means no limit, ``F = u`` (the paper's action space is ℝ); then no step counts as
            saturated.
    """

    dt: float = 0.01  # s
    duration: float = 10.0  # s
    F_max: float | None = 20.0  # N; None: no limit

    def __post_init__(self) -> None:
        for name in ("dt", "duration", "F_max"):
            v = getattr(self, name)
            if name == "F_max" and v is None:
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                hint = ", or sim.F_max=null (sim=unbounded) for no limit" if name == "F_max" else ""
                raise ValueError(f"sim.{name} must be a positive finite number, got {v!r}; "
                                 f"pass e.g. sim.{name}={getattr(SimParams, name)}{hint}")

    @property
    def steps(self) -> int:
        """Number of steps per episode, ``round(duration / dt)``."""
        return max(1, round(self.duration / self.dt))

    @property
    def action_scale(self) -> float:
        """Newtons per unit normalised action ``a ∈ [−1, 1]``: ``F_max``, or :data:`DEFAULT_ACTION_SCALE`
        (20 N) when there is no limit."""
        return float(self.F_max) if self.F_max is not None else DEFAULT_ACTION_SCALE
