"""The shipped configs are the paper.

The real Hydra config (``conf/``, composed as the CLI composes it) is checked value by value against the
paper's appendix table "Simulation Parameter Values" and its eq. 12 (reward), as transcribed below from
``seed/000_cf5bd6762f4d158a.txt``, and the built dataclasses are checked to carry the values in SI units
(1 deg/s converted to rad/s). Every interpretation switch of the table "Choices the paper leaves open"
(docs/concepts/departures.md) is pinned to its documented default.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fipwc_cli import builders as B
from fipwc_cli import config as C
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.transition import RewardSpec
from fipwc_cli.validate import compose

REPO = Path(__file__).resolve().parents[1]
PAPER_OVERRIDES = ["plant=paper", "disturbance=paper", "uncertainty=paper", "sim=paper"]

# The paper's appendix table, as printed: (value, unit).
APPENDIX = {
    "m_t": (0.019, "kg"), "m_c": (0.18, "kg"), "m_b": (0.0215, "kg"), "L": (0.32, "m"), "l": (0.16, "m"),
    "b1": (0.001, "N-s/m"), "b2": (0.001, "N-s/m"), "b3": (12.0, "N-s/m"), "k1": (2.0, "N/m"), "k2": (8.0, "N/m"),
    "dt": (0.01, "sec"), "g": (9.81, "m/s^2"),
    "kappa_zdot": (0.01, "1/s"), "kappa_phidot": (10.0, "1/s"), "kappa_thetadot": (10.0, "1/s"),
    "mu_zdot": (0.0, "m/s"), "mu_phidot": (0.0, "deg/s"), "mu_thetadot": (0.0, "deg/s"),
    "sigma_zdot": (0.1, "m/s"), "sigma_phidot": (1.0, "deg/s"), "sigma_thetadot": (1.0, "deg/s"),
}
# Eq. 12: r = −Δt (Σ wᵢ xᵢ² + 0.1 F²), w = [0.1 0.5 1 1 1.2 1]; the observation limit ±1e9 returns −1e7.
PAPER_WEIGHTS = [0.1, 0.5, 1.0, 1.0, 1.2, 1.0]
PAPER_FORCE_WEIGHT = 0.1
PAPER_BOUND = 1e9
PAPER_DIVERGED_REWARD = -1e7
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def cfg():
    return compose(PAPER_OVERRIDES)


def test_plant_is_the_appendix(cfg):
    for key in ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g"):
        assert cfg.plant[key] == APPENDIX[key][0], key
    p = B.build_plant(cfg)
    assert isinstance(p, PlantParams)
    for key in ("m_t", "m_b", "m_c", "L", "k1", "k2", "b1", "b2", "b3", "g"):
        assert getattr(p, key) == APPENDIX[key][0], key
    assert p.l == APPENDIX["l"][0]  # l = L/2 = 0.16 m, derived, as the table lists it


@pytest.mark.parametrize("channel", ["zdot", "phidot", "thetadot"])
def test_disturbance_is_the_appendix_with_units(cfg, channel):
    c = cfg.disturbance[channel]
    unit = APPENDIX[f"sigma_{channel}"][1]
    assert c.units == unit  # m/s for ż, deg/s for φ̇ and θ̇, as printed
    assert c.enabled is True
    assert c.kappa == APPENDIX[f"kappa_{channel}"][0]
    assert c.mu == APPENDIX[f"mu_{channel}"][0]
    assert c.sigma == APPENDIX[f"sigma_{channel}"][0]
    assert c.y0 == 0.0
    # Built: SI units, deg/s converted to rad/s.
    built = getattr(B.build_disturbance(cfg), channel)
    scale = DEG if unit == "deg/s" else 1.0
    assert built.kappa == APPENDIX[f"kappa_{channel}"][0]
    assert built.mu == APPENDIX[f"mu_{channel}"][0] * scale
    assert built.sigma == pytest.approx(APPENDIX[f"sigma_{channel}"][0] * scale, rel=1e-15)
    assert built.enabled and built.y0 == 0.0


def test_angular_sigma_is_one_degree_per_second_in_rad_per_second(cfg):
    d = B.build_disturbance(cfg)
    assert d.zdot.sigma == 0.1  # m/s, no conversion
    assert d.phidot.sigma == pytest.approx(0.017453292519943295, rel=1e-15)  # 1 deg/s
    assert d.thetadot.sigma == pytest.approx(0.017453292519943295, rel=1e-15)


def test_sim_and_reward_are_the_paper(cfg):
    assert cfg.sim.dt == APPENDIX["dt"][0]
    assert cfg.sim.duration == 10.0  # 10 s = 1000 steps (docs/architecture.md)
    assert list(cfg.sim.reward.weights) == PAPER_WEIGHTS
    assert cfg.sim.reward.force_weight == PAPER_FORCE_WEIGHT
    assert cfg.sim.reward.bound == PAPER_BOUND
    assert cfg.sim.reward.diverged_reward == PAPER_DIVERGED_REWARD
    s = B.build_sim(cfg)
    assert isinstance(s, SimParams) and s.dt == 0.01 and s.steps == 1000
    r = B.build_reward(cfg)
    assert list(r.weights) == PAPER_WEIGHTS
    assert r.force_weight == PAPER_FORCE_WEIGHT
    assert r.bound == PAPER_BOUND
    assert r.diverged_reward == PAPER_DIVERGED_REWARD


def test_monte_carlo_size_is_the_papers(cfg):
    assert cfg.mc.runs == 10_000  # "10,000 simulations" per control system


def test_interpretation_switches_are_the_documented_defaults(cfg):
    """docs/concepts/departures.md, "Choices the paper leaves open": each default pinned (the config value and the
    built object)."""
    d, u = cfg.disturbance, cfg.uncertainty
    assert d.sigma_is == "diffusion"
    assert d.discretization == "exact"
    assert u.enabled is True and u.spread == "std" and u.scale == 0.5
    assert cfg.plant.tip_phi_gravity is False
    assert cfg.sim.F_max == 20.0
    built = B.build_disturbance(cfg)
    assert built.sigma_is == "diffusion" and built.discretization == "exact"
    unc = B.build_uncertainty(cfg)
    assert unc == Uncertainty(enabled=True, spread="std", scale=0.5)
    assert unc.std(2.0) == 1.0  # std = 0.5·nominal, not √(0.5·nominal)
    assert B.build_plant(cfg).tip_phi_gravity is False
    assert B.build_sim(cfg).F_max == 20.0
    assert C.scenario_name(cfg) == "paper"  # the label of a study with no non-default reading


def test_ou_update_is_the_exact_discretisation_of_the_diffusion_reading(cfg):
    """The meaning of the switches, not only their strings: y ← e^{−κΔt} y + σ √((1 − e^{−2κΔt}) / 2κ) ξ."""
    a, c, s, on = B.build_disturbance(cfg).coefficients(0.01)
    kappa = np.array([0.01, 10.0, 10.0])
    sigma = np.array([0.1, DEG, DEG])
    np.testing.assert_allclose(a, np.exp(-kappa * 0.01), rtol=1e-15)
    np.testing.assert_allclose(s, sigma * np.sqrt((1 - np.exp(-2 * kappa * 0.01)) / (2 * kappa)), rtol=1e-12)
    np.testing.assert_array_equal(c, 0.0)  # μ = 0
    np.testing.assert_array_equal(on, 1.0)


def test_default_config_is_the_paper_config(cfg):
    """``fipwc mc`` with no overrides runs the paper (the groups' defaults are the paper presets)."""
    default = compose([])
    for group in ("plant", "disturbance", "uncertainty", "sim"):
        assert default[group] == cfg[group], group


def test_no_zdot_switches_off_only_the_cart_channel(cfg):
    """The paper's "no d_ż" rows: ż off, φ̇ and θ̇ kept with the paper's values."""
    nz = compose([*PAPER_OVERRIDES[:1], "disturbance=no_zdot", *PAPER_OVERRIDES[2:]])
    assert nz.disturbance.zdot.enabled is False
    for ch in ("phidot", "thetadot"):
        assert nz.disturbance[ch] == cfg.disturbance[ch], ch
    assert nz.disturbance.sigma_is == cfg.disturbance.sigma_is
    assert nz.disturbance.discretization == cfg.disturbance.discretization
    built = B.build_disturbance(nz)
    assert not built.zdot.enabled and built.phidot.enabled and built.thetadot.enabled
    assert C.scenario_name(nz) == "no_zdot"


def test_model_dataclass_defaults_are_the_paper_too(cfg):
    """The dataclasses' own defaults (used by library callers and tests) equal the built paper config."""
    assert PlantParams() == B.build_plant(cfg)
    assert OUDisturbance() == B.build_disturbance(cfg)
    assert Uncertainty() == B.build_uncertainty(cfg)
    assert SimParams() == B.build_sim(cfg)
    assert RewardSpec() == B.build_reward(cfg)


def test_schemas_are_stored_once_and_again_when_missing_or_changed(monkeypatch):
    """register_configs skips a schema already in Hydra's store (it is called before every composition), but a
    schema removed from the store, or a kind whose schema class changed, is stored again: composition still checks
    the keys."""
    import dataclasses

    from hydra.core.config_store import ConfigStore

    from fipwc_cli.controllers import registry
    from fipwc_cli.errors import ConfigError

    C.register_configs()
    repo = ConfigStore.instance().repo
    monkeypatch.delitem(repo["controller"], "pd_schema.yaml")
    C.register_configs()
    assert "pd_schema.yaml" in repo["controller"]
    with pytest.raises(ConfigError, match="gainz"):
        compose(["controller=pd", "controller.gainz=1"])

    @dataclasses.dataclass
    class Narrow:  # a replaced schema without the pd keys: every pd preset must now fail to compose
        name: str = "pd"

    monkeypatch.setitem(registry.CONTROLLERS, "pd", dataclasses.replace(registry.CONTROLLERS["pd"], schema=Narrow))
    C.register_configs()
    with pytest.raises(Exception, match="gains"):  # Hydra's own error: the preset's key is not in the schema
        compose(["controller=pd"])
    monkeypatch.undo()
    C.register_configs()
    assert compose(["controller=pd"]).controller.name == "pd"


@pytest.mark.parametrize("agent", sorted(p.stem for p in (REPO / "conf" / "agent").glob("*.yaml")))
def test_every_shipped_agent_preset_composes_and_passes_the_training_checks(agent):
    """`fipwc train --agent NAME` for every shipped preset gets past its checks (a residual base that does not
    exist, a key of another algorithm or a scenario the learner cannot train on fails here, not an hour in)."""
    from fipwc_cli.train.checks import check_train_config

    cfg = compose([f"agent={agent}"])
    check_train_config(cfg)
    assert cfg.agent.name == agent


@pytest.mark.parametrize("preset", sorted(p.stem for p in (REPO / "conf" / "controller").glob("*.yaml")))
def test_a_controller_preset_read_as_a_residual_base_is_what_hydra_composes(preset):
    """`controller_preset` (a residual's base law, the bound's warm starts) follows a preset's defaults list as Hydra
    does: a preset that inherits another (mpc_oracle from mpc, adaptive_tight from adaptive) gets its kind and every
    value it inherits, and its own values win."""
    from omegaconf import OmegaConf

    from fipwc_cli.paths import controller_preset

    own = controller_preset(preset)
    composed = OmegaConf.to_container(compose([f"controller={preset}"]).controller, resolve=True)
    assert "name" in own
    assert own == {k: composed[k] for k in own}
