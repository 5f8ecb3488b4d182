"""Models trained elsewhere: rl-zoo3's run layout and stable-baselines3's frozen observation normalisation.

rl-zoo3 (``python -m rl_zoo3.train --algo td3 --env fipwc/FIPWC-v0``) writes one folder per run::

    logs/td3/fipwc-FIPWC-v0_1/
        fipwc-FIPWC-v0.zip          the final model (what ``rl_zoo3.enjoy`` loads by default)
        best_model.zip              the best evaluation (``enjoy --load-best``), when it evaluated
        fipwc-FIPWC-v0/             the parameters: args.yml, config.yml and, with ``normalize: true``,
            vecnormalize.pkl        the VecNormalize statistics the policy was trained behind

A model trained behind ``VecNormalize`` acts on ``clip((o − μ) / sqrt(σ² + ε), ±clip_obs)`` (as float32), not
on the env's observation o. :class:`ObsNorm` applies exactly that, with the statistics frozen, as
``VecNormalize(training=False)`` does; the reward normalisation plays no part in acting and is ignored.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fipwc_cli.errors import PolicyError

STATS = "vecnormalize.pkl"


def _params_dirs(run: Path) -> list[Path]:
    """The run's parameter folders: sub-folders holding rl-zoo3's ``config.yml`` or ``args.yml``."""
    return sorted(d for d in run.iterdir()
                  if d.is_dir() and ((d / "config.yml").is_file() or (d / "args.yml").is_file()))


def model_in_run(run: Path) -> Path | None:
    """The final model of an rl-zoo3 run folder (``<env-id>.zip`` beside its ``<env-id>/`` parameters), else None."""
    for d in _params_dirs(run):
        if (run / f"{d.name}.zip").is_file():
            return run / f"{d.name}.zip"
    return None


def is_zoo_run(run: Path) -> bool:
    return run.is_dir() and model_in_run(run) is not None


def label(run: Path) -> str | None:
    """``logs/td3/fipwc-FIPWC-v0_1`` (the run folder of any of its models) → ``zoo-td3-1`` (the algorithm's
    folder and the run's number), so two zoo runs never share a label; None for a folder that is no zoo run."""
    if not is_zoo_run(run):
        return None
    stem, _, number = run.name.rpartition("_")
    tail = number if stem and number.isdigit() else run.name
    return f"zoo-{run.parent.name or 'run'}-{tail}"


def stats_file(model: Path) -> Path | None:
    """The normalisation statistics a model was trained with: ``vecnormalize.pkl`` beside it or in its run's
    ``<env-id>/`` parameter folder (rl-zoo3 saves them there, at the end and at each new best model)."""
    if (model.parent / STATS).is_file():
        return model.parent / STATS
    for d in _params_dirs(model.parent) if model.parent.is_dir() else []:
        if (d / STATS).is_file():
            return d / STATS
    return None


def normalize_requested(model: Path) -> bool:
    """Whether the run's rl-zoo3 ``config.yml`` says the policy was trained behind VecNormalize."""
    import yaml

    for d in _params_dirs(model.parent) if model.parent.is_dir() else []:
        f = d / "config.yml"
        if not f.is_file():
            continue
        try:
            # rl-zoo3 writes an OrderedDict as a list of [key, value] pairs
            raw = yaml.unsafe_load(f.read_text())
        except (yaml.YAMLError, OSError):
            return False
        items = dict(raw) if isinstance(raw, list | dict) else {}
        v = items.get("normalize", False)
        return bool(v) and str(v).lower() not in ("false", "none", "0")
    return False


@dataclass(frozen=True)
class ObsNorm:
    """Frozen VecNormalize statistics: ``f = clip((o − mean) / sqrt(var + eps), ±clip)`` (float64, then float32)."""

    mean: np.ndarray
    var: np.ndarray
    eps: float
    clip: float
    source: str = ""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        # The same operations in the same order as VecNormalize._normalize_obs, so the bits agree.
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.eps), -self.clip, self.clip).astype(np.float32)


def load_stats(path: Path, obs_shape: tuple[int, ...]) -> ObsNorm | None:
    """The observation normalisation in ``path``, checked against the model's observation shape.

    None when the file normalises rewards only. Anything fipwc cannot apply exactly is refused.
    """
    try:
        with path.open("rb") as f:
            vn = pickle.load(f)
    except Exception as e:  # a damaged or foreign pickle: name it, do not guess
        raise PolicyError(f"{str(path)!r} is not a readable VecNormalize file ({type(e).__name__}); copy it "
                          f"again from the training run, or remove it if the model was not normalised") from None
    if not getattr(vn, "norm_obs", False):
        return None
    rms = getattr(vn, "obs_rms", None)
    if isinstance(rms, dict) or getattr(vn, "norm_obs_keys", None):
        raise PolicyError(f"{str(path)!r} normalises a dict observation; FIPWC's observation is one (6,) vector, "
                          f"so it does not belong to this model")
    mean, var = (np.asarray(getattr(rms, k, None), dtype=np.float64) for k in ("mean", "var"))
    if mean.shape != tuple(obs_shape) or var.shape != tuple(obs_shape):
        raise PolicyError(f"{str(path)!r} holds statistics of shape {mean.shape}, but the model observes "
                          f"{tuple(obs_shape)}; it belongs to another model (use the vecnormalize.pkl of this run)")
    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise PolicyError(f"{str(path)!r} holds non-finite or negative statistics; copy it again from the run")
    return ObsNorm(mean, var, float(vn.epsilon), float(vn.clip_obs), str(path))

