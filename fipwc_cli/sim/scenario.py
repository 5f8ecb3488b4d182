"""A scenario: everything that defines the plant and its environment apart from the controller, and its
variants (the one place that knows what ``no_zdot`` means in code; ``conf/disturbance/no_zdot.yaml`` is the
same switch as a preset)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.transition import RewardSpec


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
    if name == "paper":
        return sc
    if name == "no_zdot":
        d = sc.disturbance
        return dataclasses.replace(sc, disturbance=dataclasses.replace(d, zdot=dataclasses.replace(d.zdot,
                                                                                                 enabled=False)))
    raise ValueError(f"unknown scenario variant {name!r}; choose from {list(VARIANTS)}")
