"""Structured-config schemas (registered with Hydra's ConfigStore) and builders that turn a
resolved config into the model's frozen dataclasses.

The schemas make unknown keys and wrong types fail at compose time; the builders
re-validate values (NaN, signs) through the dataclasses' own checks and raise
:class:`ConfigError` with a one-line message that names the key and the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf


class ConfigError(ValueError):
    """A bad config value; the message is one line naming the key and the fix."""


@dataclass
class PlantConf:
    m_t: float = 0.019  # kg, tip mass
    m_b: float = 0.0215  # kg, beam mass
    m_c: float = 0.18  # kg, cart mass
    L: float = 0.32  # m, pendulum length (l = L/2)
    k1: float = 2.0  # N/m, tip spring
    k2: float = 8.0  # N/m, midpoint spring
    b1: float = 0.001  # N·s/m, tip damping
    b2: float = 0.001  # N·s/m, midpoint damping
    b3: float = 12.0  # N·s/m, cart friction
    g: float = 9.81  # m/s²
    tip_phi_gravity: bool = False


@dataclass
class OUChannelConf:
    enabled: bool = True
    kappa: float = 10.0  # 1/s
    mu: float = 0.0
    sigma: float = 1.0
    y0: float = 0.0
    units: str = "rad/s"  # "m/s", "rad/s" or "deg/s" (deg/s is converted to rad/s)


@dataclass
class DisturbanceConf:
    name: str = "paper"
    sigma_is: str = "diffusion"
    discretization: str = "exact"
    zdot: OUChannelConf = field(default_factory=lambda: OUChannelConf(kappa=0.01, sigma=0.1, units="m/s"))
    phidot: OUChannelConf = field(default_factory=lambda: OUChannelConf(kappa=10.0, sigma=1.0, units="deg/s"))
    thetadot: OUChannelConf = field(default_factory=lambda: OUChannelConf(kappa=10.0, sigma=1.0,
                                                                           units="deg/s"))


@dataclass
class UncertaintyConf:
    name: str = "paper"
    enabled: bool = True
    spread: str = "std"
    scale: float = 0.5


@dataclass
class RewardConf:
    weights: list[float] = field(default_factory=lambda: [0.1, 0.5, 1.0, 1.0, 1.2, 1.0])
    force_weight: float = 0.1
    bound: float = 1e9
    diverged_reward: float = -1e7


@dataclass
class SimConf:
    dt: float = 0.01  # s
    duration: float = 10.0  # s
    F_max: float | None = 20.0  # N; null: no actuator limit (sim=unbounded)
    reward: RewardConf = field(default_factory=RewardConf)


@dataclass
class MCConf:
    runs: int = 10000
    chunk_size: int = 1000
    workers: int = 1  # worker processes simulating chunks in parallel (numbers do not change)
    resume: bool = False
    rerun: bool = False  # recompute even if a complete study with the same identity is stored
    studies_dir: str = "outputs/studies"
    record: bool = False  # keep full trajectories (memory: runs x steps x 6 x 8 bytes)
    bootstrap: int = 2000  # resamples for the CI of the mean
    progress: bool = True


@dataclass
class SimulateConf:
    run: int = 0  # which run of the study (seed, run) to replay
    gif: bool = False
    gif_stride: int = 5  # steps per GIF frame


@dataclass
class NoiseConf:
    kind: str = "annealed_ou"  # annealed_ou | gaussian | none (SAC explores by its own entropy)
    sigma: float = 0.3  # initial scale ε₀, in normalised action units
    sigma_min: float = 0.0  # ε at the end of the anneal
    anneal_fraction: float = 1.0  # anneal over this share of total_timesteps
    theta: float = 0.15  # OU mean reversion [1/s]
    dt: float = 0.01  # OU time step [s]


@dataclass
class AidsConf:
    obs_scale: list[float] | None = None  # divide observations by these inside the policy
    obs_clip: float = 10.0  # clamp scaled observations to ±obs_clip
    reward_scale: float = 1.0
    reward_clip: float | None = None  # floor on each scaled training reward
    terminate_angle_deg: float | None = None  # end training episodes when |φ| or |θ| exceeds this
    terminate_penalty: float = 0.0  # reward of that final step
    action_repeat: int = 1  # hold each training action for this many steps (evaluation: every step)
    action_penalty: float = 0.0  # batched env only: training reward minus this × a² per decision


@dataclass
class ResidualConf:
    base: str | None = None  # a controller preset (conf/controller/<base>.yaml): F = base(x) + scale·a
    scale: float = 10.0  # N per unit action of the learned correction


@dataclass
class AgentConf:
    name: str = "ddpg"
    algo: str = "ddpg"  # ddpg | td3 | sac
    total_timesteps: int = 100_000
    actor_layers: list[int] = field(default_factory=lambda: [64, 64])
    critic_layers: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "relu"  # relu | tanh | elu
    learning_rate: float = 1e-3
    actor_lr_scale: float = 1.0  # the actor's learning rate is learning_rate × this (the critic's is learning_rate)
    actor_warmup: int = 0  # transitions during which only the critic learns (the actor's rate is 0)
    gamma: float = 0.99
    batch_size: int = 256
    buffer_size: int = 200_000
    learning_starts: int = 1000
    train_freq: int = 1
    gradient_steps: int = 1
    tau: float = 0.005
    final_layer_init: float | None = 3e-3  # actor's last layer ~ U(±v) (Lillicrap et al.); null: SB3 default
    noise: NoiseConf = field(default_factory=NoiseConf)
    aids: AidsConf = field(default_factory=AidsConf)
    features: list[str] = field(default_factory=lambda: ["raw"])  # policy inputs (fipwc_cli/features.py)
    scenarios: list[str] = field(default_factory=lambda: ["paper"])  # training (and validation) scenarios
    residual: ResidualConf = field(default_factory=ResidualConf)
    es: dict[str, Any] = field(default_factory=dict)  # agent=es only: evolution-strategy settings
    extra: dict[str, Any] = field(default_factory=dict)  # algorithm-specific SB3 kwargs (e.g. ent_coef)


@dataclass
class TrainConf:
    out_dir: str = "outputs/models"  # the model goes to <out_dir>/<agent.name>-seed<seed>
    device: str = "cpu"  # cpu | cuda | auto
    n_envs: int = 1  # envs stepped together; > 1 (or features/residual) uses the batched FIPWCVecEnv
    eval_freq: int = 10_000  # env steps between evaluations
    eval_runs: int = 200  # MC runs per evaluation (batch engine, paper scenario)
    eval_seed: int = 10_000  # evaluation study seed, disjoint from training and from `fipwc mc`'s
    checkpoint_freq: int = 20_000  # env steps between checkpoints
    resume: bool = False
    overwrite: bool = False  # replace an existing run folder (otherwise an existing run is refused)
    progress: bool = True
    tensorboard: bool = True
    torch_threads: int = 1  # 0: leave torch's default


@dataclass
class CompareConf:
    # controller presets (conf/controller/*.yaml) or LABEL@PATH for any trained SB3 policy
    controllers: list[str] = field(default_factory=lambda: ["pd", "ddpg", "best", "nonlinear", "zero", "lqr"])
    scenarios: list[str] = field(default_factory=lambda: ["no_zdot", "paper"])  # disturbance presets
    from_dir: str | None = None  # re-render from Parquet studies only (a report or any folder of studies)
    allow_mixed: bool = False  # allow studies whose configs differ beyond controller and scenario
    figures: bool = True


@dataclass
class Config:
    seed: int = 0
    threads: int | None = None  # per job; null: cores // parallel jobs (fipwc_cli/threads.py)
    out_dir: str = "outputs"  # root of every output (--out DIR); conf/ derives the others from it
    plant: PlantConf = field(default_factory=PlantConf)
    disturbance: DisturbanceConf = field(default_factory=DisturbanceConf)
    uncertainty: UncertaintyConf = field(default_factory=UncertaintyConf)
    sim: SimConf = field(default_factory=SimConf)
    controller: Any = MISSING  # validated by fipwc_cli.controllers.build (one schema per kind)
    mc: MCConf = field(default_factory=MCConf)
    simulate: SimulateConf = field(default_factory=SimulateConf)
    agent: AgentConf = field(default_factory=AgentConf)
    train: TrainConf = field(default_factory=TrainConf)
    compare: CompareConf = field(default_factory=CompareConf)
    tune: Any = None  # `fipwc tune TARGET` only (conf/tune/<target>.yaml); checked by fipwc_cli.tune.check


def controller_preset(name: str) -> dict:
    """The controller config of preset ``name`` (``conf/controller/<name>.yaml``) as a plain dict."""
    from fipwc_cli.paths import conf_dir

    path = conf_dir() / "controller" / f"{name}.yaml"
    if not path.is_file():
        avail = sorted(p.stem for p in (conf_dir() / "controller").glob("*.yaml"))
        raise ConfigError(f"unknown controller preset {name!r}; choose one of {avail}")
    d = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    d.pop("defaults", None)
    return d


def register_configs() -> None:
    """Register the schemas; conf/config.yaml lists ``base_config`` first in its defaults."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)


# ---------------------------------------------------------------------------------------------
# builders: DictConfig -> model dataclasses
# ---------------------------------------------------------------------------------------------

def _wrap(prefix: str, fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError) as e:
        msg = str(e)
        raise ConfigError(msg if prefix in msg else f"{prefix}: {msg}") from None


def build_plant(cfg: DictConfig):
    from fipwc_cli.model.params import PlantParams

    d = OmegaConf.to_container(cfg.plant, resolve=True)
    try:
        return PlantParams(**d)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def build_sim(cfg: DictConfig):
    from fipwc_cli.model.params import SimParams

    s = cfg.sim
    return _wrap("sim", SimParams, dt=float(s.dt), duration=float(s.duration),
                 F_max=None if s.F_max is None else float(s.F_max))


def build_reward(cfg: DictConfig):
    from fipwc_cli.transition import RewardSpec

    r = cfg.sim.reward
    return _wrap("sim.reward", RewardSpec, weights=tuple(float(w) for w in r.weights),
                 force_weight=float(r.force_weight), bound=float(r.bound),
                 diverged_reward=float(r.diverged_reward))


_UNIT_SCALE = {"m/s": 1.0, "rad/s": 1.0, "deg/s": math.pi / 180.0}


def build_disturbance(cfg: DictConfig):
    from fipwc_cli.disturbances import OUChannel, OUDisturbance

    d = cfg.disturbance
    chans = {}
    for name in ("zdot", "phidot", "thetadot"):
        c = d[name]
        if c.units not in _UNIT_SCALE:
            raise ConfigError(f"disturbance.{name}.units must be one of {sorted(_UNIT_SCALE)}, got {c.units!r}")
        k = _UNIT_SCALE[c.units]
        chans[name] = _wrap(f"disturbance.{name}", OUChannel, kappa=float(c.kappa), sigma=float(c.sigma) * k,
                            mu=float(c.mu) * k, y0=float(c.y0) * k, enabled=bool(c.enabled))
    return _wrap("disturbance", OUDisturbance, sigma_is=d.sigma_is, discretization=d.discretization, **chans)


def build_uncertainty(cfg: DictConfig):
    from fipwc_cli.disturbances import Uncertainty

    u = cfg.uncertainty
    return _wrap("uncertainty", Uncertainty, enabled=bool(u.enabled), spread=u.spread, scale=float(u.scale))


def check_mc(cfg: DictConfig) -> None:
    m = cfg.mc
    if m.runs <= 0:
        raise ConfigError(f"runs must be a positive integer, got {m.runs}; pass e.g. --runs 1000")
    if m.chunk_size <= 0:
        raise ConfigError(f"mc.chunk_size must be a positive integer, got {m.chunk_size}")
    if m.workers <= 0:
        raise ConfigError(f"mc.workers must be a positive integer, got {m.workers}; pass e.g. --workers 2")
    if cfg.seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {cfg.seed}; pass e.g. --seed 0")
    if m.bootstrap < 0:
        raise ConfigError(f"mc.bootstrap must be >= 0, got {m.bootstrap}")


def scenario_name(cfg: DictConfig) -> str:
    """A short scenario label: the disturbance preset, plus every interpretation that is not the default.

    E.g. ``paper``, ``no_zdot``, ``paper+stationary_std+spread_variance``, ``paper+unbounded`` (no force
    limit, ``sim.F_max=null``). Studies that differ only in these choices can sit in one table, each row
    naming its reading of the paper.
    """
    d, u = cfg.disturbance, cfg.uncertainty
    parts = [str(d.name)]
    if d.sigma_is != "diffusion":
        parts.append(str(d.sigma_is))
    if d.discretization != "exact":
        parts.append(str(d.discretization))
    if str(u.name) not in ("paper", "variance", "none"):
        parts.append(f"unc_{u.name}")
    if not u.enabled:
        parts.append("unc_off")
    else:
        if u.spread != "std":
            parts.append(f"spread_{u.spread}")
        if float(u.scale) != 0.5:
            parts.append(f"scale_{float(u.scale):g}")
    if cfg.plant.tip_phi_gravity:
        parts.append("tip_phi_gravity")
    if cfg.sim.F_max is None:
        parts.append("unbounded")
    return "+".join(parts)


LABEL_KEYS = ("disturbance", "uncertainty")
"""Config nodes whose differences are spelled out by :func:`scenario_name` (besides the controller)."""
