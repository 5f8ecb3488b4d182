"""From the ``agent`` and ``train`` config to a stable-baselines3 model: the algorithm (from
:data:`fipwc_cli.algorithms.ALGORITHMS`), its exploration noise, its networks and policy inputs; and its logger
(:func:`make_logger`: progress.csv, continued by a resumed run, and TensorBoard)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from fipwc_cli.errors import ConfigError
from fipwc_cli.train.checks import resolve_device, uses_batched_env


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
        if n.kind == "annealed_gaussian":
            return GaussianActionNoise(1, float(n.sigma), seed=seed * 1000 + i, sigma_min=float(n.sigma_min),
                                       anneal_steps=steps)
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
        from fipwc_cli.builders import action_map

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
    from fipwc_cli.algorithms import ALGORITHMS
    from fipwc_cli.train.algos import trainer_class

    cls = trainer_class(a.algo)
    extra_defaults = dict(ALGORITHMS[a.algo].defaults)
    extra = {**extra_defaults, **dict(a.extra or {})}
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


def _appending_csv(filename: str):
    """SB3's CSV log (``progress.csv``), continued rather than truncated by a resumed run."""
    import os

    from stable_baselines3.common.logger import CSVOutputFormat

    class _AppendingCSV(CSVOutputFormat):
        def __init__(self, filename: str) -> None:  # SB3's own __init__ truncates: not called
            existed = os.path.isfile(filename) and os.path.getsize(filename) > 0
            self.file = open(filename, "r+" if existed else "w+")  # closed by SB3's close()
            self.separator, self.quotechar = ",", '"'
            # SB3 rewrites the file from the top when a new key appears, so it must know the earlier keys.
            self.keys = [k for k in self.file.readline().rstrip("\n").split(",") if k] if existed else []
            self.file.seek(0, os.SEEK_END)

    return _AppendingCSV(filename)


def make_logger(d: Path, tensorboard: bool):
    """The SB3 logger of a run: progress.csv (appended to on --resume) and TensorBoard events."""
    from stable_baselines3.common.logger import Logger, make_output_format

    formats = [_appending_csv(str(d / "progress.csv"))]
    if tensorboard:
        formats.append(make_output_format("tensorboard", str(d)))
    return Logger(folder=str(d), output_formats=formats)
