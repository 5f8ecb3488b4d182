"""Structured-config schemas (registered with Hydra's ConfigStore).

The schemas make unknown keys and wrong types fail at compose time. The paper's values live in the YAML
presets (``conf/``) and in the domain dataclasses (:mod:`fipwc_cli.model.params`,
:mod:`fipwc_cli.disturbances`, :mod:`fipwc_cli.transition`); the schemas here only type the keys. The
builders that turn a resolved config into those dataclasses are :mod:`fipwc_cli.builders`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig

from fipwc_cli.errors import ConfigError

# The physical nodes are typed here and valued in conf/ (plant, disturbance, uncertainty, sim): the paper's
# numbers are written in the YAML presets and in the domain dataclasses, never a third time here.

@dataclass
class PlantConf:
    m_t: float = MISSING  # kg, tip mass
    m_b: float = MISSING  # kg, beam mass
    m_c: float = MISSING  # kg, cart mass
    L: float = MISSING  # m, pendulum length (l = L/2)
    k1: float = MISSING  # N/m, tip spring
    k2: float = MISSING  # N/m, midpoint spring
    b1: float = MISSING  # N·s/m, tip damping
    b2: float = MISSING  # N·s/m, midpoint damping
    b3: float = MISSING  # N·s/m, cart friction
    g: float = MISSING  # m/s²
    tip_phi_gravity: bool = MISSING


@dataclass
class OUChannelConf:
    enabled: bool = MISSING
    kappa: float = MISSING  # 1/s
    mu: float = MISSING
    sigma: float = MISSING
    y0: float = MISSING
    units: str = MISSING  # "m/s", "rad/s" or "deg/s" (deg/s is converted to rad/s)


@dataclass
class DisturbanceConf:
    name: str = MISSING
    sigma_is: str = MISSING
    discretization: str = MISSING
    zdot: OUChannelConf = field(default_factory=OUChannelConf)
    phidot: OUChannelConf = field(default_factory=OUChannelConf)
    thetadot: OUChannelConf = field(default_factory=OUChannelConf)


@dataclass
class UncertaintyConf:
    name: str = MISSING
    enabled: bool = MISSING
    spread: str = MISSING
    scale: float = MISSING


@dataclass
class RewardConf:
    weights: list[float] = MISSING
    force_weight: float = MISSING
    bound: float = MISSING
    diverged_reward: float = MISSING


@dataclass
class SimConf:
    dt: float = MISSING  # s
    duration: float = MISSING  # s
    F_max: float | None = MISSING  # N; null: no actuator limit (sim=unbounded)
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
    reuse_any_label: bool = True  # a stored study of the same identity under another label is reused, not redone
    shards: int = 1  # the study's runs split into this many shards (fipwc_cli/study_shards.py); no number changes
    shard: int | None = None  # which shard this process computes (0..shards-1); null: the whole study
    backend: str = "local"  # local (this process, or mc.workers processes) | ray (Ray tasks: fipwc_cli/study_ray.py)
    ray_address: str | None = None  # mc.backend=ray: null starts a local Ray with mc.workers CPUs; auto or ray://...


@dataclass
class SimulateConf:
    run: int = 0  # which run of the study (seed, run) to replay
    gif: bool = False
    gif_stride: int = 5  # steps per GIF frame


@dataclass
class NoiseConf:
    kind: str = "annealed_ou"  # annealed_ou | gaussian | annealed_gaussian | none (SAC explores by its own entropy)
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
    reward_log: float | None = None  # c0: a decision's cost c becomes c0·log(1 + c/c0) (fipwc_cli/train/aids.py)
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
    features: list[str] = field(default_factory=lambda: ["raw"])  # policy inputs (fipwc_cli/policy_inputs.py)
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
    keep_checkpoints: int = 2  # the newest checkpoints kept (each holds the model and the replay buffer)
    resume: bool = False
    overwrite: bool = False  # replace an existing run folder (otherwise an existing run is refused)
    progress: bool = True
    tensorboard: bool = True
    torch_threads: int = 1  # 0: leave torch's default


@dataclass
class CompareConf:
    # controller presets (conf/controller/*.yaml) or LABEL@PATH for any trained SB3 policy
    controllers: list[str] = field(default_factory=lambda: ["pd", "ddpg", "best", "memory", "nonlinear", "adaptive",
                                                            "zero", "lqr"])
    scenarios: list[str] = field(default_factory=lambda: ["no_zdot", "paper"])  # disturbance presets
    # learned methods over several training seeds: method -> comma list of run folders (globs) or shipped:NAME
    seeds: dict[str, str] = field(default_factory=dict)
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
    controller: Any = MISSING  # typed per kind: conf/controller/*.yaml name <kind>_schema (controllers.registry)
    mc: MCConf = field(default_factory=MCConf)
    simulate: SimulateConf = field(default_factory=SimulateConf)
    agent: AgentConf = field(default_factory=AgentConf)
    train: TrainConf = field(default_factory=TrainConf)
    compare: CompareConf = field(default_factory=CompareConf)
    tune: Any = None  # `fipwc tune TARGET` only (conf/tune/<target>.yaml); checked by fipwc_cli.tune.check


def register_configs() -> None:
    """Register the schemas; conf/config.yaml lists ``base_config`` first in its defaults, and each controller
    preset its kind's ``<name>_schema``."""
    from fipwc_cli.controllers.registry import CONTROLLERS

    cs = ConfigStore.instance()
    # Storing converts each dataclass to a config (about a sixth of a composition's time), so a schema is stored
    # once per process and again only when it is missing (a cleared store) or its kind's schema class changed.
    if "base_config.yaml" not in cs.repo:
        cs.store(name="base_config", node=Config)
    # One schema per option of the controller group (as Hydra's structured-config tutorial does for a group):
    # each preset lists `<name>_schema` in its defaults, so a wrong key fails at composition.
    for k in CONTROLLERS.values():
        if _STORED.get(k.name) is not k.schema or f"{k.name}_schema.yaml" not in cs.repo.get("controller", {}):
            cs.store(group="controller", name=f"{k.name}_schema", node=k.schema)
            _STORED[k.name] = k.schema


_STORED: dict[str, type] = {}  # controller kind -> the schema class stored for it (register_configs)


BACKENDS = ("local", "ray")


def check_mc(cfg: DictConfig) -> None:
    from fipwc_cli.results.identity import valid_runs

    m = cfg.mc
    if not valid_runs(m.runs):
        raise ConfigError(f"runs must be a positive integer, got {m.runs}; pass e.g. --runs 1000")
    if m.chunk_size <= 0:
        raise ConfigError(f"mc.chunk_size must be a positive integer, got {m.chunk_size}")
    if m.workers <= 0:
        raise ConfigError(f"mc.workers must be a positive integer, got {m.workers}; pass e.g. --workers 2")
    if cfg.seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {cfg.seed}; pass e.g. --seed 0")
    if m.bootstrap < 0:
        raise ConfigError(f"mc.bootstrap must be >= 0, got {m.bootstrap}")
    if m.get("backend", "local") not in BACKENDS:
        raise ConfigError(f"mc.backend must be one of {', '.join(BACKENDS)}, got {m.backend!r}; pass e.g. "
                          f"mc.backend=ray")
    _check_shards(m)


def _check_shards(m: DictConfig) -> None:
    """``mc.shards`` is a positive integer and ``mc.shard`` null or in ``0 .. shards-1`` (fipwc_cli/study_shards.py);
    a shard computes its chunks in its own process, and does not restart the other shards' study."""
    shards, shard = m.get("shards", 1), m.get("shard")
    if not isinstance(shards, int) or isinstance(shards, bool) or shards < 1:
        raise ConfigError(f"mc.shards must be a positive integer, got {shards!r}; pass e.g. mc.shards=16")
    if shard is None:
        return
    if not isinstance(shard, int) or isinstance(shard, bool) or not 0 <= shard < shards:
        raise ConfigError(f"mc.shard must be null or an integer in 0..{shards - 1} (mc.shards={shards}), got "
                          f"{shard!r}; pass e.g. mc.shards=16 mc.shard=3, or a sweep mc.shard='range(0,16)'")
    if m.get("rerun", False):
        raise ConfigError("mc.rerun=true cannot be combined with mc.shard (each shard would restart the others' "
                          "study); delete the study folder to recompute it, or run it without mc.shard")
    if m.get("backend", "local") != "local":
        raise ConfigError(f"mc.shard computes its chunks in this process, so mc.backend must be local, got "
                          f"{m.get('backend')!r}; with mc.backend=ray the driver sends every chunk (no mc.shard)")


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
