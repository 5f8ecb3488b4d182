"""From the ``agent`` and ``train`` config to a stable-baselines3 model, with clear errors."""

from __future__ import annotations

import math

from omegaconf import DictConfig

from fipwc_cli.config import ConfigError

ALGOS = ("ddpg", "td3", "sac", "es")
ACTIVATIONS = ("relu", "tanh", "elu")
NOISES = ("annealed_ou", "gaussian", "none")
DEVICES = ("cpu", "cuda", "auto")


def check_train_config(cfg: DictConfig) -> None:
    """Validate the agent and train nodes (one-line :class:`ConfigError` naming the key)."""
    a, t = cfg.agent, cfg.train
    if a.algo not in ALGOS:
        raise ConfigError(f"unknown agent algorithm {a.algo!r}; choose agent=ddpg, ddpg_paper, td3, sac or es")
    if a.activation not in ACTIVATIONS:
        raise ConfigError(f"agent.activation must be one of {list(ACTIVATIONS)}, got {a.activation!r}")
    if a.noise.kind not in NOISES:
        raise ConfigError(f"agent.noise.kind must be one of {list(NOISES)}, got {a.noise.kind!r}")
    for key in ("total_timesteps", "batch_size", "buffer_size", "train_freq", "gradient_steps"):
        if int(a[key]) <= 0:
            raise ConfigError(f"agent.{key} must be a positive integer, got {a[key]}")
    if int(a.learning_starts) < 0:
        raise ConfigError(f"agent.learning_starts must be >= 0, got {a.learning_starts}")
    for key in ("learning_rate", "tau"):
        v = float(a[key])
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"agent.{key} must be a positive number, got {a[key]}")
    if not (math.isfinite(float(a.actor_lr_scale)) and float(a.actor_lr_scale) > 0):
        raise ConfigError(f"agent.actor_lr_scale must be a positive number, got {a.actor_lr_scale}")
    if int(a.actor_warmup) < 0:
        raise ConfigError(f"agent.actor_warmup must be >= 0 transitions, got {a.actor_warmup}")
    if not (0 < float(a.gamma) <= 1):
        raise ConfigError(f"agent.gamma must be in (0, 1], got {a.gamma}")
    for key in ("actor_layers", "critic_layers"):
        if a.algo == "es" and key == "actor_layers" and len(a[key]) == 0:
            continue  # ES may search a linear policy (no hidden layer)
        if not a[key] or any(int(n) <= 0 for n in a[key]):
            raise ConfigError(f"agent.{key} must be a non-empty list of positive sizes, got {list(a[key])}")
    for key in ("sigma", "sigma_min", "theta", "dt"):
        v = float(a.noise[key])
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"agent.noise.{key} must be a non-negative number, got {a.noise[key]}")
    if a.aids.obs_scale is not None:
        sc = list(a.aids.obs_scale)
        if len(sc) != 6 or not all(math.isfinite(float(v)) and float(v) > 0 for v in sc):
            raise ConfigError(f"agent.aids.obs_scale must be 6 positive numbers or null, got {sc}")
    if int(a.aids.action_repeat) < 1:
        raise ConfigError(f"agent.aids.action_repeat must be a positive integer, got {a.aids.action_repeat}")
    from fipwc_cli.features import FeatureError, check

    try:
        names = check(list(a.features))
    except FeatureError as e:
        raise ConfigError(str(e)) from None
    if names != ("raw",) and a.aids.obs_scale is not None:
        raise ConfigError("agent.aids.obs_scale applies to raw observations only; the feature groups in "
                          "agent.features are already scaled: set agent.aids.obs_scale=null")
    scen = list(a.scenarios)
    if not scen or len(set(scen)) != len(scen) or any(x not in ("paper", "no_zdot") for x in scen):
        raise ConfigError(f"agent.scenarios must list 'paper' and/or 'no_zdot' once each, got {scen}")
    if scen != ["paper"] and not uses_batched_env(cfg):
        raise ConfigError("agent.scenarios other than [paper] need the batched env (train.n_envs > 1)")
    ap = float(a.aids.action_penalty)
    if not (math.isfinite(ap) and ap >= 0):
        raise ConfigError(f"agent.aids.action_penalty must be a non-negative number, got {a.aids.action_penalty}")
    if ap > 0 and not uses_batched_env(cfg):
        raise ConfigError("agent.aids.action_penalty needs the batched env (train.n_envs > 1 or agent.features)")
    if uses_batched_env(cfg) and a.aids.terminate_angle_deg is not None:
        raise ConfigError("agent.aids.terminate_angle_deg needs the single Gymnasium env (train.n_envs=1, "
                          "agent.features=[raw], no residual); set it to null")
    if a.residual.base is not None:
        rs = float(a.residual.scale)
        if not (math.isfinite(rs) and rs > 0):
            raise ConfigError(f"agent.residual.scale must be a positive number of newtons, got {a.residual.scale}")
        from fipwc_cli.config import controller_preset

        base = controller_preset(str(a.residual.base))
        if base.get("name") == "policy":
            raise ConfigError(f"agent.residual.base must be a classical law (pd, lqr, nonlinear, zero), "
                              f"got {a.residual.base!r}")
    if t.device not in DEVICES:
        raise ConfigError(f"train.device must be one of {list(DEVICES)}, got {t.device!r}")
    for key in ("n_envs", "eval_freq", "eval_runs", "checkpoint_freq"):
        if int(t[key]) <= 0:
            raise ConfigError(f"train.{key} must be a positive integer, got {t[key]}")
    if int(cfg.seed) < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {cfg.seed}")
    if a.algo == "es":
        from fipwc_cli.train.es import es_settings

        es_settings(cfg)
    elif a.extra:
        import inspect

        from fipwc_cli.train.algos import SB3_CLASSES

        allowed = set(inspect.signature(SB3_CLASSES[a.algo].__init__).parameters) - {"self", "policy", "env"}
        bad = sorted(set(a.extra) - allowed)
        if bad:
            raise ConfigError(f"agent.extra has key(s) {bad} that {a.algo.upper()} does not accept; "
                              f"see stable-baselines3's {a.algo.upper()} arguments")


def uses_batched_env(cfg: DictConfig) -> bool:
    """Training steps the batched :class:`~fipwc_cli.train.vecenv.FIPWCVecEnv` unless it is the legacy
    single-env setup (one env, raw observations, no residual), which keeps the Gymnasium env and its aids."""
    a = cfg.agent
    return int(cfg.train.n_envs) > 1 or list(a.features) != ["raw"] or a.residual.base is not None


def action_map(cfg: DictConfig):
    """The :class:`~fipwc_cli.controllers.action.ActionMap` of ``cfg.agent`` (base law resolved to its config)."""
    from fipwc_cli.config import controller_preset
    from fipwc_cli.controllers.action import ActionMap

    r = cfg.agent.residual
    if r.base is None:
        # The policy's own bound travels with it: evaluating under another sim.F_max (or none) keeps it.
        # Trained with no limit (sim.F_max=null), a plain policy's unit action is DEFAULT_ACTION_SCALE (20 N).
        from fipwc_cli.model.params import DEFAULT_ACTION_SCALE

        return ActionMap(scale=float(DEFAULT_ACTION_SCALE if cfg.sim.F_max is None else cfg.sim.F_max))
    base = controller_preset(str(r.base))
    base.setdefault("label", str(r.base))
    return ActionMap(base=base, scale=float(r.scale))


def algo_class(name: str):
    from fipwc_cli.train.algos import DDPG, SAC, TD3

    return {"ddpg": DDPG, "td3": TD3, "sac": SAC}[name]


def resolve_device(name: str) -> str:
    """``auto`` picks cuda when a GPU is visible, else cpu; ``cuda`` without a GPU is an error."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train.device=cuda but no CUDA device is visible; use train.device=cpu or auto")
    return name


def action_noise(a: DictConfig, seed: int, n_envs: int):
    from stable_baselines3.common.noise import VectorizedActionNoise

    from fipwc_cli.train.noise import AnnealedOUActionNoise, GaussianActionNoise

    n = a.noise
    if n.kind == "none":
        return None
    # Each env's noise is annealed over its own share of the steps.
    steps = max(1, int(float(n.anneal_fraction) * int(a.total_timesteps) / n_envs))

    def make(i: int):
        if n.kind == "gaussian":
            return GaussianActionNoise(1, float(n.sigma), seed=seed * 1000 + i)
        return AnnealedOUActionNoise(1, float(n.sigma), float(n.sigma_min), steps, theta=float(n.theta),
                                     dt=float(n.dt), seed=seed * 1000 + i)

    if n_envs == 1:
        return make(0)
    vec = VectorizedActionNoise(make(0), n_envs)
    vec.noises = [make(i) for i in range(n_envs)]
    return vec


def policy_kwargs(a: DictConfig, cfg: DictConfig | None = None) -> dict:
    import torch.nn as nn

    from fipwc_cli.train.features import PolicyInputs, ScaledObs

    act = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}[a.activation]
    kw: dict = {"net_arch": {"pi": [int(x) for x in a.actor_layers], "qf": [int(x) for x in a.critic_layers]},
                "activation_fn": act}
    if cfg is not None and uses_batched_env(cfg):
        kw["features_extractor_class"] = PolicyInputs
        kw["features_extractor_kwargs"] = {"features": [str(f) for f in a.features],
                                           "action_map": action_map(cfg).to_dict()}
    elif a.aids.obs_scale is not None:
        kw["features_extractor_class"] = ScaledObs
        kw["features_extractor_kwargs"] = {"scale": [float(v) for v in a.aids.obs_scale],
                                           "clip": float(a.aids.obs_clip)}
    return kw


def make_model(cfg: DictConfig, env, tensorboard_log: str | None):
    """A fresh SB3 model for ``cfg.agent`` on ``env`` (a VecEnv), seeded by ``cfg.seed``."""
    a = cfg.agent
    cls = algo_class(a.algo)
    extra = dict(a.extra or {})
    kwargs = {
        "learning_rate": float(a.learning_rate), "buffer_size": int(a.buffer_size),
        "learning_starts": int(a.learning_starts), "batch_size": int(a.batch_size), "tau": float(a.tau),
        "gamma": float(a.gamma), "train_freq": int(a.train_freq), "gradient_steps": int(a.gradient_steps),
        "policy_kwargs": policy_kwargs(a, cfg), "seed": int(cfg.seed), "device": resolve_device(cfg.train.device),
        "tensorboard_log": tensorboard_log, "verbose": 0,
        "actor_lr_scale": float(a.actor_lr_scale), "actor_warmup": int(a.actor_warmup),
    }
    noise = action_noise(a, int(cfg.seed), env.num_envs)
    if noise is not None:
        kwargs["action_noise"] = noise
    try:
        model = cls("MlpPolicy", env, **kwargs, **extra)
    except TypeError as e:
        raise ConfigError(f"agent.extra has a key {a.algo.upper()} does not accept: {e}") from None
    if a.final_layer_init is not None:
        init_final_layer(model, float(a.final_layer_init), int(cfg.seed))
    return model


def init_final_layer(model, v: float, seed: int) -> None:
    """Draw the actor's output layer from U(−v, v), as DDPG's authors do (Lillicrap et al., 2016).

    The first policy is then close to F = 0, which is a fair start here (the open-loop plant is
    stable for ~89% of the draws), instead of a random state feedback that can destabilise it.
    """
    import torch

    actor = model.actor
    last = actor.mu if isinstance(actor.mu, torch.nn.Linear) else \
        [m for m in actor.mu if isinstance(m, torch.nn.Linear)][-1]
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for t in (last.weight, last.bias):
            t.copy_(torch.rand(t.shape, generator=g) * 2 * v - v)
    target = getattr(model, "actor_target", None)
    if target is not None:
        target.load_state_dict(actor.state_dict())
