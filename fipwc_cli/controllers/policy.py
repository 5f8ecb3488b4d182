"""A trained stable-baselines3 actor (DDPG, TD3 or SAC) as a batch controller.

One batched forward pass per step serves every run of a chunk. A small MLP actor (TD3/DDPG, or SAC's
deterministic action; hidden layers up to 256 units) runs in numpy with the model's weights
(:mod:`fipwc_cli.controllers.mlp`); any other actor is called directly on a float32 tensor under
``torch.inference_mode()``, with no SB3 per-sample overhead. Its output is the normalised action
a ∈ [−1, 1]; the force is
``a · F_max`` [N] (in general the model's recorded action map, :mod:`fipwc_cli.controllers.action`: a plain
policy keeps the bound it trained with; a model without one uses ``sim.F_max``, or 20 N when
``sim.F_max`` is null). Observations are built by :func:`fipwc_cli.transition.observe`,
as the env builds them.

``path`` may be a file, a run folder (fipwc's, or rl-zoo3's: :mod:`fipwc_cli.controllers.zoo`), or
``shipped:NAME`` for a policy that ships with the package (``shipped:ddpg`` is the default DDPG policy). A
model trained behind VecNormalize acts on its frozen normalised observation (``vecnormalize.pkl``, found as
rl-zoo3 stores it).

``precision`` (:data:`PRECISIONS`): ``float64`` (the default) evaluates a small actor in numpy in float64, in
fixed blocks of rows: fast, and a run's numbers do not depend on its chunk. ``float32`` calls the torch actor
on one row at a time and rescales its action as ``model.predict`` does, in float32, so every run reproduces
SB3's own rollout of the model in the Gymnasium env (tested); it is much slower
(benchmarks/policy_precision.py). The two agree in the
mean; single runs can differ, because the closed loop is chaotic enough to grow a last-bit difference.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from fipwc_cli import policy_inputs as feats
from fipwc_cli.algorithms import ACTOR_LOADERS
from fipwc_cli.controllers import zoo
from fipwc_cli.controllers.action import ActionMap, PlainMap
from fipwc_cli.controllers.base import Controller, ForwardsHooks
from fipwc_cli.errors import ControllerError, PolicyError
from fipwc_cli.model.params import DEFAULT_ACTION_SCALE
from fipwc_cli.transition import observe

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "policies"
PRECISIONS = ("float64", "float32")


def resolve_path(path: str | None) -> Path:
    if not path:
        raise PolicyError("controller=policy needs a model file: pass controller.path=PATH "
                          "(e.g. outputs/models/ddpg-seed0/model.zip) or use controller=ddpg for the shipped one")
    if str(path).startswith("shipped:"):
        name = str(path).split(":", 1)[1]
        p = SHIPPED_DIR / name / "model.zip"
        if not p.is_file():
            avail = sorted(d.name for d in SHIPPED_DIR.iterdir() if (d / "model.zip").is_file()) \
                if SHIPPED_DIR.is_dir() else []
            raise PolicyError(f"no shipped policy {name!r}; available: {avail}")
        return p
    p = Path(path)
    if not p.exists():
        raise PolicyError(f"model file {str(path)!r} not found; train one with `fipwc train` "
                          f"or pass controller.path=PATH to an SB3 .zip")
    if p.is_dir():
        if (p / "model.zip").is_file():
            return p / "model.zip"
        if (final := zoo.model_in_run(p)) is not None:  # rl-zoo3's final model, as `rl_zoo3.enjoy` loads it
            return final
        raise PolicyError(f"{str(path)!r} is a directory without model.zip (nor an rl-zoo3 run's <env-id>.zip); "
                          f"pass the .zip file")
    return p


def policy_label(path: str | None) -> str:
    """A readable default label: ``shipped:ddpg`` → ``ddpg``; ``outputs/models/td3-seed1/model.zip`` →
    ``td3-seed1`` (its run folder); a model of an rl-zoo3 run → ``zoo-td3-1`` (:func:`zoo.label`); any other
    file → its stem."""
    if not path:
        return "policy"
    if str(path).startswith("shipped:"):
        return str(path).split(":", 1)[1] or "policy"
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    if (zl := zoo.label(folder)) is not None:
        return zl
    if (folder / "config.yaml").is_file() and (folder / "model.zip").exists():
        return folder.name
    return p.stem


def _inspect(p: Path) -> str:
    """Check the file is an SB3 DDPG/TD3/SAC zip with a (6,) observation; returns 'td3' or 'sac'."""
    try:
        with zipfile.ZipFile(p) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, OSError, EOFError) as e:
        raise PolicyError(f"{str(p)!r} is not a readable stable-baselines3 model ({type(e).__name__}); "
                          f"it may be truncated — retrain or copy it again") from None
    module = (data.get("policy_class") or {}).get("__module__", "")
    kind = ACTOR_LOADERS.get(module)
    if kind is None:
        raise PolicyError(f"{str(p)!r} holds a {module or 'unknown'} policy; fipwc evaluates DDPG, TD3 or SAC "
                          f"actors (stable_baselines3 td3/sac policies)")
    return kind


def load_sb3_model(path: str | Path, device: str = "cpu"):
    """Load the SB3 model at ``path`` (DDPG and TD3 share TD3's policy class).

    A file is loaded once per process (keyed by its path, size and modification time): the CLI checks a
    policy before the run and then runs it, and loading costs seconds.
    """
    p = resolve_path(None if path is None else str(path))
    st = p.stat()
    return _load(str(p.resolve()), st.st_size, st.st_mtime_ns, device), p


@lru_cache(maxsize=4)
def _load(path: str, size: int, mtime_ns: int, device: str):
    p = Path(path)
    kind = _inspect(p)
    from stable_baselines3 import SAC, TD3

    cls = TD3 if kind == "td3" else SAC
    try:
        return cls.load(p, device=device)
    except Exception as e:
        raise PolicyError(f"could not load {str(p)!r} as a stable-baselines3 model "
                          f"({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None


BLOCK = 1024
"""Rows per forward pass. torch's matrix kernels round differently for different batch sizes, so a run's
action would depend on how many runs share its batch (measured: a few actions in 3,000 changed in the last
bit), and the model is chaotic enough to turn that into different episodes. Evaluating in zero-padded blocks
of a fixed size makes each run's action independent of its chunk (tested)."""


def model_inputs(model) -> tuple[tuple[str, ...], ActionMap]:
    """The policy inputs and action map a model was trained with (recorded in its policy kwargs).

    Models without that record (plain SB3 models, or ``obs_scale`` ones) see the raw observation
    and act as ``a · F_max`` (``a · 20 N`` when ``sim.F_max`` is null). ``model`` may also be the
    policy kwargs dict itself (a model file read without building the model).
    """
    pk = model if isinstance(model, dict) else getattr(model, "policy_kwargs", None)
    kw = (pk or {}).get("features_extractor_kwargs") or {}
    if "features" not in kw:
        return feats.RAW, ActionMap()
    return feats.check(kw["features"]), ActionMap.from_dict(kw.get("action_map"))


def _check_spaces(features, obs_shape, act_shape, source: str) -> None:
    want = (feats.dim(features),)
    if tuple(obs_shape) != want:
        raise PolicyError(f"{source or 'the model'} expects inputs of shape {tuple(obs_shape)}, "
                          f"but its recorded features {list(features)} give {want}; the file does not match its "
                          f"feature set (retrain it, or it was trained on another environment)")
    if tuple(act_shape) != (1,):
        raise PolicyError(f"{source or 'the model'} has actions of shape {tuple(act_shape)}, FIPWC needs (1,)")


def _build_map(amap: ActionMap, sim, build_base, source: str):
    """The model's recorded action map under ``sim``; ``build_base(conf)`` builds a residual's base law."""
    if amap.base is None:
        return amap.function(sim)
    if build_base is None:
        raise PolicyError(f"{source or 'the model'} is a residual policy: its base law must be built "
                          f"(load it through fipwc_cli.builders)")
    try:
        return amap.function(sim, build_base(dict(amap.base)))
    except ControllerError as e:
        raise PolicyError(f"{source or 'the model'}: its base law is invalid ({e})") from None


class PolicyController(ForwardsHooks, Controller):
    """``u = ActionMap(x, a)`` for a torch actor ``a`` (inputs (N, d) float32 → actions (N, 1) in [−1, 1]).

    An MLP actor up to :data:`~fipwc_cli.controllers.mlp.MAX_WIDTH` units wide is evaluated in numpy with
    the model's weights (:mod:`fipwc_cli.controllers.mlp`; it matches ``model.predict`` to better than 1e-6,
    tested); ``numpy=False`` or any other actor uses torch.

    The inputs are :func:`fipwc_cli.policy_inputs.compute` of the state, the previous state and the last
    action, so the controller remembers the previous step; the batch engine calls :meth:`reset`
    before each rollout.
    """

    def __init__(self, actor, F_max: float | None, bound: float, name: str = "policy", deterministic_kw: bool = False,
                 source: str = "", features=feats.RAW, action_map=None, steps: int = 1000, numpy: bool = True,
                 mlp=None, obs_norm: zoo.ObsNorm | None = None, per_row_space=None) -> None:
        if mlp is None:
            import torch

            from fipwc_cli.controllers.mlp import from_sb3_actor

            self.torch = torch
            actor = actor.eval()
            self.device = next(actor.parameters()).device
            # Small actors run in numpy (controllers.mlp): no torch call per step. None: the actor stays in torch.
            mlp = from_sb3_actor(actor, deterministic_kw) if numpy else None
        self.actor = actor  # None when read from a file straight into numpy (load_policy_controller)
        self.mlp = mlp
        self.F_max = F_max
        self.bound = bound
        self.name = name
        self.source = source
        self._kw = {"deterministic": True} if deterministic_kw else {}
        self.features = feats.check(features)
        self.history = feats.History(self.features, steps)
        scale = DEFAULT_ACTION_SCALE if F_max is None else F_max
        self._u = action_map or PlainMap(scale)
        self.obs_norm = obs_norm
        # (low, high) of the model's action space: float32 mode, one torch call per row (module docstring)
        self.per_row_space = per_row_space

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Normalised actions (N,) for float32 inputs (N, d): one forward pass per block of BLOCK rows."""
        if self.per_row_space is not None:
            return self._actions_per_row(obs)
        if self.mlp is not None:
            return np.clip(self.mlp.actions(obs), -1.0, 1.0)
        n = obs.shape[0]
        padded = np.zeros((-(-n // BLOCK) * BLOCK, obs.shape[1]), dtype=np.float32)
        padded[:n] = obs
        x = self.torch.from_numpy(padded).to(self.device)
        with self.torch.inference_mode():
            a = self.torch.cat([self.actor(x[s:s + BLOCK], **self._kw) for s in range(0, len(x), BLOCK)])
        return np.clip(a.cpu().numpy()[:n, 0].astype(np.float64), -1.0, 1.0)

    def _actions_per_row(self, obs: np.ndarray) -> np.ndarray:
        """``model.predict`` row by row: the float32 actor on a batch of one, then SB3's rescaling from [−1, 1]
        to the action space in float32 (``low + 0.5·(a + 1)·(high − low)``, not the identity in float32)."""
        low, high = self.per_row_space
        out = np.empty(obs.shape[0])
        with self.torch.inference_mode():
            for i in range(obs.shape[0]):
                a = self.actor(self.torch.from_numpy(obs[i:i + 1]).to(self.device), **self._kw).cpu().numpy()
                out[i] = (low + (0.5 * (a.reshape(-1) + 1.0) * (high - low)))[0]
        return np.clip(out, -1.0, 1.0)

    def inputs(self, x: np.ndarray) -> np.ndarray:
        if self.features == feats.RAW:
            o = observe(x, self.bound)
            return o if self.obs_norm is None else self.obs_norm(o)
        return self.history.inputs(x)

    @property
    def action_map(self):
        """``u(x (N, 6), a (N,)) → (N,)`` [N]: the map from the policy's action to the requested force."""
        return self._u

    @property
    def hook_target(self):
        return self._u  # the contract's hooks reach the action map: a residual's base law

    def reset(self, n: int) -> None:
        self.history.reset(n)
        super().reset(n)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        a = self.actions(self.inputs(x))
        self.history.record(x, a)
        return self._u(x, a)

    def __repr__(self) -> str:
        return f"PolicyController({self.source})"


def controller_from_model(model, sim, reward, source: str = "", build_base=None, precision: str = "float64",
                          obs_norm: zoo.ObsNorm | None = None) -> PolicyController:
    """Wrap an in-memory SB3 model's actor (used for evaluation during training too)."""
    from stable_baselines3 import SAC

    features, amap = model_inputs(model)
    _check_spaces(features, model.observation_space.shape, model.action_space.shape, source)
    u = _build_map(amap, sim, build_base, source)
    space = (model.action_space.low, model.action_space.high) if precision == "float32" else None
    return PolicyController(model.policy.actor, sim.F_max, reward.bound, deterministic_kw=isinstance(model, SAC),
                            source=source, features=features, action_map=u, steps=sim.steps,
                            numpy=precision == "float64", obs_norm=obs_norm, per_row_space=space)


def normalization_note(conf) -> str | None:
    """One line for the log when the policy of controller config ``conf`` acts behind frozen statistics."""
    if conf.get("name") != "policy" or not conf.get("path"):
        return None
    f = zoo.stats_file(resolve_path(str(conf.get("path"))))
    return None if f is None else (f"Applying the frozen observation normalisation in {f} (observations only, as "
                                   f"VecNormalize(training=False)); its hash is part of the study's identity")


def normalization(p: Path, features, obs_shape) -> zoo.ObsNorm | None:
    """The frozen observation normalisation of the model file ``p`` (None without one); refuses what fipwc
    cannot apply: statistics for another observation, or a run that says it normalised but left no file."""
    f = zoo.stats_file(p)
    if f is None:
        if zoo.normalize_requested(p):
            raise PolicyError(f"{str(p)!r} was trained with normalize: true (its run's config.yml), but no "
                              f"{zoo.STATS} is beside it or in its <env-id>/ folder; copy the run's {zoo.STATS} there")
        return None
    if tuple(features) != feats.RAW:
        raise PolicyError(f"{str(p)!r} records fipwc policy inputs {list(features)} and has a {zoo.STATS} beside it; "
                          f"fipwc's inputs are scaled already, so the file does not belong to this model: move it")
    return zoo.load_stats(f, tuple(obs_shape))


@lru_cache(maxsize=4)
def _load_light(path: str, size: int, mtime_ns: int):
    """``(data, mlp)`` of a model file read without building the model, or None if the file needs SB3 itself."""
    from stable_baselines3.common.save_util import load_from_zip_file

    from fipwc_cli.controllers.mlp import from_sb3_state_dict

    kind = _inspect(Path(path))
    try:
        data, params, _ = load_from_zip_file(path, device="cpu", print_system_info=False)
    except Exception:  # anything unusual: the full load below gives the user-facing error
        return None
    mlp = from_sb3_state_dict((params or {}).get("policy") or {}, (data.get("policy_kwargs") or {}).get(
        "activation_fn"), kind == "sac")
    if mlp is None or "observation_space" not in data or "action_space" not in data:
        return None
    return data, mlp


def load_policy_controller(path: str | None, sim, reward, device: str = "cpu", build_base=None,
                           precision: str = "float64") -> PolicyController:
    """The policy in the model file ``path`` as a batch controller.

    A plain MLP actor is read straight from the file's weights (:func:`~fipwc_cli.controllers.mlp.from_sb3_state_dict`);
    anything else (``device`` other than cpu, or ``precision="float32"``) loads the whole SB3 model.
    """
    if precision not in PRECISIONS:
        raise PolicyError(f"controller.precision={precision!r} is not one of {list(PRECISIONS)}; "
                          f"use float64 (fast, the default) or float32 (SB3's own rollouts, run for run)")
    p = resolve_path(None if path is None else str(path))
    light = None
    if device == "cpu" and precision == "float64":
        st = p.stat()
        light = _load_light(str(p.resolve()), st.st_size, st.st_mtime_ns)
    if light is None:
        model, p = load_sb3_model(path, device=device)
        norm = normalization(p, model_inputs(model)[0], model.observation_space.shape)
        return controller_from_model(model, sim, reward, source=str(p), build_base=build_base, precision=precision,
                                     obs_norm=norm)
    data, mlp = light
    features, amap = model_inputs(data.get("policy_kwargs") or {})
    _check_spaces(features, data["observation_space"].shape, data["action_space"].shape, str(p))
    norm = normalization(p, features, data["observation_space"].shape)
    u = _build_map(amap, sim, build_base, str(p))
    return PolicyController(None, sim.F_max, reward.bound, source=str(p), features=features, action_map=u,
                            steps=sim.steps, mlp=mlp, obs_norm=norm)


@dataclass
class PolicyConf:
    name: str = "policy"
    label: str | None = None
    path: str | None = None  # a model .zip, its run folder (fipwc's or rl-zoo3's), or shipped:NAME
    device: str = "cpu"
    precision: str = "float64"  # float64 (numpy, fast) | float32 (SB3's model.predict, run for run): PRECISIONS


def build_policy(conf: dict, sc, build_base=None) -> PolicyController:
    """A trained policy from ``conf.path``; ``build_base(conf)`` builds a residual's base law."""
    return load_policy_controller(conf.get("path"), sim=sc.sim, reward=sc.reward, device=conf.get("device") or "cpu",
                                  build_base=build_base, precision=conf.get("precision") or "float64")
