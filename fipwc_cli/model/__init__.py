"""The FIPWC model: parameters, the one copy of the physics, integrators and linearisation."""

from fipwc_cli.model.dynamics import energy, mass_matrix, xdot
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams

__all__ = ["UNCERTAIN", "PlantParams", "SimParams", "energy", "mass_matrix", "rk4_step", "xdot"]
