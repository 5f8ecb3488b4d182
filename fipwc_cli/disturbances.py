r"""Stochastic disturbances (three OU processes) and parametric uncertainty, with per-run streams.

**Common random numbers.** Run ``i`` of a study with seed ``s`` draws everything
from ``run_rng(s, i)``, a PCG64 generator keyed by ``SeedSequence([s, i])``, in
this fixed order:

1. five standard normals for the uncertain parameters ``k1, k2, b1, b2, b3``;
2. three standard normals per step (ż, φ̇, θ̇ channels), step after step.

Switched-off channels still consume their draws, so every controller and every
scenario meets the same plant and the same gusts in run ``i``, and a run does not
depend on the chunk it was computed in.

**OU process** (paper eq. 7): ``dy = κ (μ − y) dt + σ dW``, ``y(0) = y0``.

* ``discretization="exact"`` (default):
  ``y ← μ + (y − μ) e^{−κ dt} + σ √((1 − e^{−2κ dt}) / (2κ)) ξ``, ξ ~ N(0, 1)
* ``discretization="euler"`` (Euler-Maruyama, keras-rl's):
  ``y ← y + κ (μ − y) dt + σ √dt ξ``

``sigma_is="diffusion"`` (default, keras-rl's convention) reads σ as the diffusion
coefficient above, so the stationary std is ``σ/√(2κ)``. ``sigma_is="stationary_std"``
reads σ as that stationary std, i.e. the diffusion coefficient is ``σ √(2κ)``.

The sample ``y`` is **added to the rate state after each integration step**
(the paper's "sampled and added to the associated state value"): ż in m/s, φ̇
and θ̇ in rad/s (the paper's 1 deg/s is converted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fipwc_cli.model.params import UNCERTAIN, PlantParams


@register_jitable
def ou_update(a, c, s, on, y, xi):
    """One OU update ``y ← (a·y + c + s·ξ)·on``: elementwise on numpy arrays, or per channel in a kernel."""
    return (a * y + c + s * xi) * on


def run_rng(seed: int, run: int) -> np.random.Generator:
    """The random stream of run ``run`` of a study with seed ``seed`` (see module docstring)."""
    if seed < 0 or run < 0:
        raise ValueError(f"seed and run must be non-negative integers, got seed={seed}, run={run}")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(run)])))


@dataclass(frozen=True)
class OUChannel:
    """One OU process. Units: those of the rate it is added to (m/s or rad/s); κ in 1/s."""

    kappa: float
    sigma: float
    mu: float = 0.0
    y0: float = 0.0
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("kappa", "sigma", "mu", "y0"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"OU {name} must be finite, got {v!r}")
        if self.kappa <= 0:
            raise ValueError(f"OU kappa must be positive, got {self.kappa!r}")
        if self.sigma < 0:
            raise ValueError(f"OU sigma must be non-negative, got {self.sigma!r}")


@dataclass(frozen=True)
class OUDisturbance:
    """The three OU disturbances on (ż, φ̇, θ̇). Defaults are the paper's appendix values."""

    zdot: OUChannel = field(default_factory=lambda: OUChannel(kappa=0.01, sigma=0.1))  # m/s
    phidot: OUChannel = field(default_factory=lambda: OUChannel(kappa=10.0, sigma=math.radians(1.0)))
    thetadot: OUChannel = field(default_factory=lambda: OUChannel(kappa=10.0, sigma=math.radians(1.0)))
    sigma_is: str = "diffusion"  # or "stationary_std"
    discretization: str = "exact"  # or "euler"

    def __post_init__(self) -> None:
        if self.sigma_is not in ("diffusion", "stationary_std"):
            raise ValueError(f"disturbance.sigma_is must be 'diffusion' or 'stationary_std', "
                             f"got {self.sigma_is!r}")
        if self.discretization not in ("exact", "euler"):
            raise ValueError(f"disturbance.discretization must be 'exact' or 'euler', "
                             f"got {self.discretization!r}")

    @property
    def channels(self) -> tuple[OUChannel, OUChannel, OUChannel]:
        return (self.zdot, self.phidot, self.thetadot)

    def coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per-channel ``(a, c, s, on)`` of the update ``y ← a·y + c + s·ξ``, masked by ``on``."""
        kap = np.array([c.kappa for c in self.channels])
        mu = np.array([c.mu for c in self.channels])
        sig = np.array([c.sigma for c in self.channels])
        on = np.array([1.0 if c.enabled else 0.0 for c in self.channels])
        diff = sig * np.sqrt(2 * kap) if self.sigma_is == "stationary_std" else sig
        if self.discretization == "exact":
            a = np.exp(-kap * dt)
            s = diff * np.sqrt(-np.expm1(-2 * kap * dt) / (2 * kap))
        else:
            a = 1.0 - kap * dt
            s = diff * math.sqrt(dt)
        return a, (1.0 - a) * mu, s, on

    def stationary_std(self) -> np.ndarray:
        """Theoretical stationary std of each channel's continuous-time process."""
        kap = np.array([c.kappa for c in self.channels])
        sig = np.array([c.sigma for c in self.channels])
        return sig if self.sigma_is == "stationary_std" else sig / np.sqrt(2 * kap)

    def initial(self, n: int) -> np.ndarray:
        """Initial OU state y0 for n runs, shape (n, 3); zero on disabled channels."""
        y0 = np.array([c.y0 if c.enabled else 0.0 for c in self.channels])
        return np.broadcast_to(y0, (n, 3)).copy()

    def step(self, y: np.ndarray, xi: np.ndarray, dt: float, coefficients=None) -> np.ndarray:
        """Advance OU states ``y`` (n, 3) by one step with standard normals ``xi`` (n, 3).

        ``coefficients`` (from :meth:`coefficients`) may be passed to skip recomputing them every step.
        """
        a, c, s, on = self.coefficients(dt) if coefficients is None else coefficients
        return ou_update(a, c, s, on, y, xi)

    def paths(self, xi: np.ndarray, dt: float) -> np.ndarray:
        """Whole OU histories from pre-drawn normals ``xi`` (n, steps, 3) → (n, steps, 3).

        Entry ``[:, k]`` is the sample added after step k (the first is already
        one update away from y0, as keras-rl's ``sample()`` returns).
        """
        n, steps, _ = xi.shape
        y = self.initial(n)
        out = np.empty_like(xi)
        for k in range(steps):
            y = self.step(y, xi[:, k], dt)
            out[:, k] = y
        return out


SCALE_MAX = 1e6
"""The largest ``uncertainty.scale``: a spread of 10⁶ × nominal is far past any physical reading and still finite."""


@dataclass(frozen=True)
class Uncertainty:
    """Parametric uncertainty: each of k1, k2, b1, b2, b3 ~ |N(nominal, s²)|, drawn once per run.

    ``spread="std"`` (default): s = ``scale`` · nominal (the paper's "50% of nominal").
    ``spread="variance"``: s² = ``scale`` · nominal (the literal "covariance of 50%").
    ``enabled=False`` keeps the nominal plant (the draws are still consumed).
    """

    enabled: bool = True
    spread: str = "std"
    scale: float = 0.5

    def __post_init__(self) -> None:
        if self.spread not in ("std", "variance"):
            raise ValueError(f"uncertainty.spread must be 'std' or 'variance', got {self.spread!r}")
        if not (math.isfinite(self.scale) and self.scale >= 0):
            raise ValueError(f"uncertainty.scale must be a non-negative number, got {self.scale!r}")
        if self.scale > SCALE_MAX:  # the draws would overflow to inf (scale=1e308 crashed mid-study)
            raise ValueError(f"uncertainty.scale={self.scale:g} is more than {SCALE_MAX:g}, beyond which the draws "
                             f"leave the sizes the model computes finitely; pass e.g. uncertainty.scale=0.5")

    def std(self, nominal: float) -> float:
        return self.scale * nominal if self.spread == "std" else math.sqrt(self.scale * nominal)

    def apply(self, nominal: PlantParams, xi: np.ndarray) -> PlantParams:
        """Plant(s) for standard normals ``xi`` of shape (5,) or (N, 5), columns in UNCERTAIN order."""
        if not self.enabled:
            if xi.ndim == 1:
                return nominal
            return nominal.replace(**{n: np.full(xi.shape[0], nominal.nominal_of(n)) for n in UNCERTAIN})
        vals = {}
        for j, name in enumerate(UNCERTAIN):
            nom = nominal.nominal_of(name)
            v = np.abs(nom + self.std(nom) * xi[..., j])
            vals[name] = float(v) if np.ndim(v) == 0 else v
        return nominal.replace(**vals)


@njit(cache=True)
def _fill_normals(g, out):  # pragma: no cover - jit
    """``out[:] = g.standard_normal(out.shape)``: the same numbers (numba implements numpy's ziggurat on the
    same bit generator; tested), faster than numpy's call per run. Drawing in two threads is slower: seeding each
    run's generator holds the GIL (benchmarks/mc_throughput.py)."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = g.standard_normal()


def draw_runs(seed: int, runs: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw the standard normals of the given runs: ``(param_xi (n, 5), ou_xi (n, steps, 3))``.

    Each run uses its own stream, so the result for run i never depends on which
    other runs are drawn with it.
    """
    n = len(runs)
    pxi = np.empty((n, len(UNCERTAIN)))
    oxi = np.empty((n, steps, 3))
    for j in range(n):
        g = run_rng(seed, int(runs[j]))
        _fill_normals(g, pxi[j])
        _fill_normals(g, oxi[j])
    return pxi, oxi
