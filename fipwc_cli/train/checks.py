"""Checks of the ``agent`` and ``train`` config (one-line :class:`~fipwc_cli.errors.ConfigError` naming the key),
before anything is written."""

from __future__ import annotations

import math

from omegaconf import DictConfig

from fipwc_cli.algorithms import ALGORITHMS
from fipwc_cli.errors import ConfigError
from fipwc_cli.sim.scenario import VARIANTS

ACTIVATIONS = ("relu", "tanh", "elu")
NOISES = ("annealed_ou", "gaussian", "annealed_gaussian", "none")
DEVICES = ("cpu", "cuda", "auto")


def check_train_config(cfg: DictConfig) -> None:
    """Validate the agent and train nodes (one-line :class:`ConfigError` naming the key), topic by topic, in
    this order: the choices, the learner's numbers, the networks and exploration noise, the policy inputs, the
    scenarios and training aids, the residual's base law, the train node, the algorithm's own options."""
    a = cfg.agent
    _check_choices(a)
    _check_learner(a)
    _check_networks_and_noise(a)
    _check_inputs(a)
    _check_scenarios_and_aids(cfg)
    if a.residual.base is not None:
        _check_residual(cfg)
    _check_train_node(cfg)
    _check_algorithm_options(cfg)


def _check_choices(a: DictConfig) -> None:
    if a.algo not in ALGORITHMS:
        raise ConfigError(f"unknown agent algorithm {a.algo!r}; choose agent.algo from {sorted(ALGORITHMS)} "
                          f"(presets: agent=ddpg, ddpg_paper, td3, sac or es)")
    if a.activation not in ACTIVATIONS:
        raise ConfigError(f"agent.activation must be one of {list(ACTIVATIONS)}, got {a.activation!r}")
    if a.noise.kind not in NOISES:
        raise ConfigError(f"agent.noise.kind must be one of {list(NOISES)}, got {a.noise.kind!r}")


def _check_learner(a: DictConfig) -> None:
    """The SB3 learner's counts, rates and discount."""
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


def _check_networks_and_noise(a: DictConfig) -> None:
    for key in ("actor_layers", "critic_layers"):
        if a.algo == "es" and key == "actor_layers" and len(a[key]) == 0:
            continue  # ES may search a linear policy (no hidden layer)
        if not a[key] or any(int(n) <= 0 for n in a[key]):
            raise ConfigError(f"agent.{key} must be a non-empty list of positive sizes, got {list(a[key])}")
    for key in ("sigma", "sigma_min", "theta", "dt"):
        v = float(a.noise[key])
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"agent.noise.{key} must be a non-negative number, got {a.noise[key]}")


def _check_inputs(a: DictConfig) -> None:
    """The policy inputs: the feature groups, or raw observations with their scaling and action repeat."""
    if a.aids.obs_scale is not None:
        sc = list(a.aids.obs_scale)
        if len(sc) != 6 or not all(math.isfinite(float(v)) and float(v) > 0 for v in sc):
            raise ConfigError(f"agent.aids.obs_scale must be 6 positive numbers or null, got {sc}")
    if int(a.aids.action_repeat) < 1:
        raise ConfigError(f"agent.aids.action_repeat must be a positive integer, got {a.aids.action_repeat}")
    from fipwc_cli.policy_inputs import FeatureError, check

    try:
        names = check(list(a.features))
    except FeatureError as e:
        raise ConfigError(str(e)) from None
    if names != ("raw",) and a.aids.obs_scale is not None:
        raise ConfigError("agent.aids.obs_scale applies to raw observations only; the feature groups in "
                          "agent.features are already scaled: set agent.aids.obs_scale=null")


def _check_scenarios_and_aids(cfg: DictConfig) -> None:
    """The training scenarios, and the aids that need the batched env (or the single Gymnasium env)."""
    a = cfg.agent
    scen = list(a.scenarios)
    if not scen or len(set(scen)) != len(scen) or any(x not in VARIANTS for x in scen):
        raise ConfigError(f"agent.scenarios must list each of {list(VARIANTS)} at most once (at least one), "
                          f"got {scen}")
    if scen != ["paper"] and not uses_batched_env(cfg):
        raise ConfigError("agent.scenarios other than [paper] need the batched env (train.n_envs > 1)")
    rl = a.aids.get("reward_log")
    if rl is not None:
        if not (math.isfinite(float(rl)) and float(rl) > 0):
            raise ConfigError(f"agent.aids.reward_log must be a positive cost per decision or null, got {rl}")
        if not uses_batched_env(cfg):
            raise ConfigError("agent.aids.reward_log needs the batched env (train.n_envs > 1 or agent.features)")
    ap = float(a.aids.action_penalty)
    if not (math.isfinite(ap) and ap >= 0):
        raise ConfigError(f"agent.aids.action_penalty must be a non-negative number, got {a.aids.action_penalty}")
    if ap > 0 and not uses_batched_env(cfg):
        raise ConfigError("agent.aids.action_penalty needs the batched env (train.n_envs > 1 or agent.features)")
    if uses_batched_env(cfg) and a.aids.terminate_angle_deg is not None:
        raise ConfigError("agent.aids.terminate_angle_deg needs the single Gymnasium env (train.n_envs=1, "
                          "agent.features=[raw], no residual); set it to null")


def _check_residual(cfg: DictConfig) -> None:
    """``agent.residual``: its scale, and a base law a residual can be trained on by this algorithm."""
    a = cfg.agent
    rs = float(a.residual.scale)
    if not (math.isfinite(rs) and rs > 0):
        raise ConfigError(f"agent.residual.scale must be a positive number of newtons, got {a.residual.scale}")
    from fipwc_cli.paths import controller_preset

    base = controller_preset(str(a.residual.base), cfg.get("out_dir"))
    from fipwc_cli.controllers.registry import kind_of

    if kind_of(base.get("name")).memory and a.algo != "es":
        # The batched training env restarts its rows one by one; a base law with per-run memory is reset
        # only with a whole chunk of runs, as ES's rollouts and every evaluation do.
        raise ConfigError(f"agent.residual.base={a.residual.base!r} keeps per-run memory; train a residual on "
                          f"it with agent=es (or agent=es_memory), not {a.algo!r}")
    if base.get("name") == "policy":
        raise ConfigError(f"agent.residual.base must be a classical law (pd, lqr, nonlinear, zero), "
                          f"got {a.residual.base!r}")


def _check_train_node(cfg: DictConfig) -> None:
    t = cfg.train
    if t.device not in DEVICES:
        raise ConfigError(f"train.device must be one of {list(DEVICES)}, got {t.device!r}")
    for key in ("n_envs", "eval_freq", "eval_runs", "checkpoint_freq"):
        if int(t[key]) <= 0:
            raise ConfigError(f"train.{key} must be a positive integer, got {t[key]}")
    if int(cfg.seed) < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {cfg.seed}")


def _check_algorithm_options(cfg: DictConfig) -> None:
    """``agent.es`` for agent=es; ``agent.extra``, the keyword arguments the SB3 algorithm accepts, otherwise."""
    a = cfg.agent
    if a.algo == "es":
        from fipwc_cli.train.es import es_settings

        es_settings(cfg)
    elif a.extra:
        import inspect

        allowed = set(inspect.signature(ALGORITHMS[a.algo].sb3().__init__).parameters) - {"self", "policy", "env"}
        bad = sorted(set(a.extra) - allowed)
        if bad:
            raise ConfigError(f"agent.extra has key(s) {bad} that {a.algo.upper()} does not accept; "
                              f"see stable-baselines3's {a.algo.upper()} arguments")


def uses_batched_env(cfg: DictConfig) -> bool:
    """Training steps the batched :class:`~fipwc_cli.train.vecenv.FIPWCVecEnv` unless it is the legacy
    single-env setup (one env, raw observations, no residual), which keeps the Gymnasium env and its aids."""
    a = cfg.agent
    return int(cfg.train.n_envs) > 1 or list(a.features) != ["raw"] or a.residual.base is not None


def resolve_device(name: str) -> str:
    """``auto`` picks cuda when a GPU is visible, else cpu; ``cuda`` without a GPU is an error."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train.device=cuda but no CUDA device is visible; use train.device=cpu or auto")
    return name


