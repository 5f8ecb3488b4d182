"""``fipwc train``: a real SB3 training loop on ``fipwc/FIPWC-v0``.

The run folder is ``<train.out_dir>/<agent.name>-seed<seed>`` and holds::

    config.yaml           resolved config of the run
    model.zip             final model;  best_model.zip: best periodic evaluation
    checkpoints/          ckpt_<steps>/: model, replay buffer and the logs at that step, one atomic folder
                          (fipwc_cli/train/checkpoints.py; --resume continues from the newest)
    evaluations.csv       periodic evaluation on fixed seeds (batch MC engine, paper reward)
    monitor-*.csv         training episodes (rewards as shaped by the training aids)
    progress.csv, tb/     SB3 logs (CSV and TensorBoard)
    learning_curve.png    evaluation and training curves
    train_info.json       wall time, steps per second, versions

Training episodes redraw the plant and the disturbances at every reset, as in
the paper. Evaluation always uses the paper's reward and divergence rule. The SB3 callbacks (evaluation,
checkpoints, progress) are :mod:`fipwc_cli.train.callbacks`; ``agent=es`` trains in :mod:`fipwc_cli.train.es`.

Faults (docs/reliability.md): one process trains a run folder at a time (a second is refused, naming the
first's pid). A checkpoint is written every ``train.checkpoint_freq`` decisions and at the end of training
(``train.keep_checkpoints`` are kept). SIGINT and SIGTERM stop the run after the current step with a checkpoint,
whatever disposition was inherited (``nohup``). ``--resume`` continues from the newest checkpoint, restoring the
logs as they were then; without a checkpoint, or on a finished run whose target is not larger, it is refused.
A checkpoint records the run's wall time so far, so train_info.json's ``wall_seconds`` after a resume counts every
session up to the checkpoint, also when the earlier one was stopped or killed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli import logs
from fipwc_cli.errors import ConfigError, Interrupted
from fipwc_cli.results import lock
from fipwc_cli.results.atomic import write_pointer
from fipwc_cli.results.store import write_json, write_text
from fipwc_cli.train import checkpoints
from fipwc_cli.train.algos import trainer_class
from fipwc_cli.train.checks import check_train_config, resolve_device
from fipwc_cli.train.sb3_model import make_logger, make_model


def run_dir(cfg: DictConfig) -> Path:
    return Path(cfg.train.out_dir) / f"{cfg.agent.name}-seed{int(cfg.seed)}"


def make_env(cfg: DictConfig, d: Path, index: int):
    from stable_baselines3.common.monitor import Monitor

    from fipwc_cli.builders import scenario_from_cfg
    from fipwc_cli.env import FIPWCEnv
    from fipwc_cli.train.wrappers import TrainingAids

    sc = scenario_from_cfg(cfg)
    aids = cfg.agent.aids

    def _make():
        env = FIPWCEnv(plant=sc.plant, disturbance=sc.disturbance, uncertainty=sc.uncertainty, sim=sc.sim,
                       reward=sc.reward)
        env = TrainingAids(env, reward_scale=float(aids.reward_scale),
                           reward_clip=None if aids.reward_clip is None else float(aids.reward_clip),
                           terminate_angle_deg=None if aids.terminate_angle_deg is None
                           else float(aids.terminate_angle_deg),
                           terminate_penalty=float(aids.terminate_penalty),
                           action_repeat=int(aids.action_repeat))
        # --resume continues the episode log instead of truncating it (SB3 writes no header when appending).
        f = d / f"monitor-{index}.monitor.csv"
        return Monitor(env, filename=str(d / f"monitor-{index}"),
                       override_existing=not (cfg.train.resume and f.is_file() and f.stat().st_size > 0))

    return _make


def make_vec_env(cfg: DictConfig, d: Path):
    """The training envs: the batched :class:`FIPWCVecEnv` (see ``uses_batched_env``), else Gymnasium envs."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from fipwc_cli.builders import action_function
    from fipwc_cli.train.checks import uses_batched_env

    if uses_batched_env(cfg):
        from fipwc_cli.builders import scenario_from_cfg
        from fipwc_cli.train.vecenv import TRAIN_STREAM_BASE, FIPWCVecEnv

        aids = cfg.agent.aids
        sc = scenario_from_cfg(cfg)
        return FIPWCVecEnv(sc, int(cfg.train.n_envs), TRAIN_STREAM_BASE + int(cfg.seed),
                           features=list(cfg.agent.features), action_fn=action_function(cfg, sc),
                           action_repeat=int(aids.action_repeat), reward_scale=float(aids.reward_scale),
                           reward_clip=None if aids.reward_clip is None else float(aids.reward_clip),
                           reward_log=None if aids.get("reward_log") is None else float(aids.reward_log),
                           action_penalty=float(aids.action_penalty), variants=list(cfg.agent.scenarios),
                           monitor=d / "monitor-0.csv")
    return DummyVecEnv([make_env(cfg, d, i) for i in range(int(cfg.train.n_envs))])


def check_run_folder(cfg: DictConfig) -> None:
    """Refuse, before anything is written, a device that is not there, an existing run that was not meant to
    be replaced, contradictory options, and a ``--resume`` with nothing to continue (one-line :class:`ConfigError`)."""
    resolve_device(cfg.train.device)
    if int(cfg.train.get("keep_checkpoints", 2)) < 1:
        raise ConfigError(f"train.keep_checkpoints must be a positive integer, got {cfg.train.keep_checkpoints}")
    d = run_dir(cfg)
    if cfg.train.overwrite and cfg.train.resume:
        raise ConfigError(f"--resume continues run {d} and --overwrite replaces it: pass one of them")
    if d.exists() and any(d.iterdir()) and not (cfg.train.overwrite or cfg.train.resume):
        raise ConfigError(f"run folder {d} exists: use --resume to continue it or --overwrite to replace it")
    if not cfg.train.resume:
        return
    ck = checkpoints.latest(d)
    if ck is None:
        old = checkpoints.legacy(d) or sorted((d / "checkpoints").glob("es_state.pkl"))
        why = (f"only checkpoints of an older fipwc ({old[-1].name}), which cannot be verified" if old
               else "no complete checkpoint")
        raise ConfigError(f"cannot resume {d}: it has {why}; drop --resume and pass --overwrite to start over")
    total, unit = target(cfg)
    if ck[1] >= total and finished(d, ck[1]):
        raise ConfigError(f"run {d} has finished {ck[1]:,} {unit} and the target is {total:,}: pass a larger "
                          f"target (--steps, or agent.es.generations for agent=es) to extend it")


def finished(d: Path, steps: int) -> bool:
    """Run ``d`` ended normally at ``steps`` (its train_info.json, written last, records that length)."""
    try:
        info = json.loads((d / "train_info.json").read_text())
    except (OSError, ValueError):
        return False
    done = info.get("total_timesteps", info.get("generations")) if isinstance(info, dict) else None
    return isinstance(done, int) and done >= steps and (d / "model.zip").is_file()


def target(cfg: DictConfig) -> tuple[int, str]:
    """The run's length and its unit: decisions (SB3 learners) or generations (ES)."""
    if cfg.agent.algo == "es":
        from fipwc_cli.train.es import es_settings

        return int(es_settings(cfg)["generations"]), "generations"
    return int(cfg.agent.total_timesteps), "decisions"


def latest_checkpoint(d: Path) -> tuple[Path, int] | None:
    return checkpoints.latest(d)


def _restore_noise(model, steps: int, n_envs: int) -> None:
    from fipwc_cli.train.noise import AnnealedOUActionNoise

    noise = getattr(model, "action_noise", None)
    for n in getattr(noise, "noises", [noise]):
        if isinstance(n, AnnealedOUActionNoise):
            n.calls = steps // n_envs


def _empty(d: Path) -> None:
    """Remove a run folder's content (not its lock)."""
    for p in d.iterdir():
        if p.name != lock.LOCK:
            shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()


def train(cfg: DictConfig, hydra_dir: Path | None = None) -> Path:
    """Train ``cfg.agent`` and return the run folder (see module docstring)."""
    check_train_config(cfg)
    check_run_folder(cfg)
    d = run_dir(cfg)
    d.mkdir(parents=True, exist_ok=True)
    with lock.exclusive(d, "Training run", wait=False):
        return _train_locked(cfg, d, hydra_dir)


def _train_locked(cfg: DictConfig, d: Path, hydra_dir: Path | None) -> Path:
    import torch

    if int(cfg.train.torch_threads) > 0:
        torch.set_num_threads(int(cfg.train.torch_threads))
    ckpt = checkpoints.latest(d) if cfg.train.resume else None
    state = _start_session(d, ckpt)
    write_text(d / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.agent.algo == "es":
        return _train_es(cfg, d, hydra_dir, ckpt)
    return _train_sb3(cfg, d, hydra_dir, ckpt, state)


def _start_session(d: Path, ckpt: tuple[Path, int] | None) -> dict:
    """A new run empties its folder; a resumed one drops a killed session's half-written checkpoint and puts the
    checkpoint's logs back (no duplicate rows). Returns the checkpoint's state.json ({} for a new run)."""
    if ckpt is None:
        _empty(d)  # asked for (--overwrite), or a new run
        return {}
    for p in (d / checkpoints.FOLDER).glob(".ckpt_*"):  # a killed run's half-written checkpoint
        shutil.rmtree(p, ignore_errors=True)
    checkpoints.restore_run_files(d, ckpt[0])  # the logs as they were at the checkpoint: no duplicate rows
    return checkpoints.read_state(ckpt[0])


def _sb3_model(cfg: DictConfig, d: Path, ckpt: tuple[Path, int] | None, tb: str | None):
    """The SB3 model and its decisions so far: a new one, or the checkpoint's with its replay buffer and noise."""
    env = make_vec_env(cfg, d)
    if ckpt is None:
        return make_model(cfg, env, tb), 0
    path, done = ckpt
    model = trainer_class(cfg.agent.algo).load(path / "model.zip", env=env, device=resolve_device(cfg.train.device),
                                               tensorboard_log=tb)
    if (path / "replay_buffer.pkl").is_file():
        model.load_replay_buffer(path / "replay_buffer.pkl")
    _restore_noise(model, done, int(cfg.train.n_envs))
    logs.info(f"Resuming {d.name} from {done:,} of {int(cfg.agent.total_timesteps):,} decisions "
              f"(logs are appended to).")
    return model, done


def _train_sb3(cfg: DictConfig, d: Path, hydra_dir: Path | None, ckpt: tuple[Path, int] | None,
               state: dict) -> Path:
    from fipwc_cli.train.callbacks import Clock, MCEvalCallback, save_checkpoint

    total, keep = int(cfg.agent.total_timesteps), int(cfg.train.keep_checkpoints)
    tb = str(d / "tb") if cfg.train.tensorboard else None
    model, done = _sb3_model(cfg, d, ckpt, tb)
    model.set_logger(make_logger(d, bool(tb)))
    best = state.get("best")
    evalcb = MCEvalCallback(cfg, d, total, best=-float("inf") if ckpt is not None and best is None else best)
    evalcb.best_step = state.get("best_step")
    # The earlier sessions' wall time, up to the checkpoint (before checkpoints recorded it: the last finished one's).
    prev = load_info(d) if done and (d / "train_info.json").exists() else {}
    clock = Clock(state.get("wall_seconds", prev.get("wall_seconds") or 0.0))
    remaining = max(0, total - done)
    _learn(cfg, d, model, evalcb, clock, remaining, fresh=ckpt is None)
    wall = clock.session()
    if remaining:
        evalcb.evaluate()  # the final model, after its last update
    # The end of training leaves a checkpoint too, so --resume with a larger target extends a finished run.
    final = save_checkpoint(model, d, int(model.num_timesteps), keep, evalcb.best, evalcb.best_step,
                            clock.before + wall)
    checkpoints.publish(final / "model.zip", d / "model.zip")
    if not (d / "best_model.zip").exists():
        shutil.copyfile(d / "model.zip", d / "best_model.zip")
    _write_sb3_info(cfg, d, model, done, remaining, clock.before + wall, wall)
    return _publish(d, hydra_dir)


def _learn(cfg: DictConfig, d: Path, model, evalcb, clock, remaining: int, fresh: bool) -> None:
    """``model.learn`` for the ``remaining`` decisions with the callbacks; on SIGINT/SIGTERM a checkpoint, then
    :class:`Interrupted`."""
    from stable_baselines3.common.callbacks import CallbackList

    from fipwc_cli.train.callbacks import CheckpointCallback, ProgressCallback, save_checkpoint
    from fipwc_cli.train.signals import stop_on_signals

    total = int(cfg.agent.total_timesteps)
    with stop_on_signals("the current step") as flag:
        clock.start()
        try:
            if remaining:
                model.learn(total_timesteps=remaining, reset_num_timesteps=fresh,
                            callback=CallbackList([evalcb, CheckpointCallback(cfg, d, evalcb, flag, clock.total),
                                                   ProgressCallback(total, bool(cfg.train.progress))]),
                            tb_log_name="run")
        except KeyboardInterrupt:
            flag.signum = 2
        if flag:
            steps = int(model.num_timesteps)
            save_checkpoint(model, d, steps, int(cfg.train.keep_checkpoints), evalcb.best, evalcb.best_step,
                            clock.total())
            raise Interrupted(f"training stopped by {flag.name} at {steps:,} decisions; checkpoint saved in "
                              f"{d / 'checkpoints'}; to continue, rerun the same command with --resume") from None


def _write_sb3_info(cfg: DictConfig, d: Path, model, done: int, remaining: int, wall_total: float,
                    wall: float) -> None:
    """train_info.json, rewritten at every end: ``wall_seconds`` is the whole run's (all its sessions)."""
    import torch

    info = {"agent": cfg.agent.name, "algo": cfg.agent.algo, "seed": int(cfg.seed),
            "total_timesteps": int(cfg.agent.total_timesteps), "resumed_from": done,
            "wall_seconds": round(wall_total, 2), "wall_seconds_this_session": round(wall, 2),
            "steps_per_second": round(remaining / wall, 1) if remaining and wall > 0 else None,
            "n_envs": int(cfg.train.n_envs), "device": str(model.device), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads()}
    write_json(d / "train_info.json", info)


def _publish(d: Path, hydra_dir: Path | None, **curve) -> Path:
    """The learning curve (``curve``: its options), the closing log line and Hydra's ``model_dir.txt``; returns
    the run folder."""
    from fipwc_cli.report.figures import learning_curve

    learning_curve(d, d / "learning_curve.png", **curve)
    logs.info(f"Model written to {d / 'model.zip'} (best evaluation: {d / 'best_model.zip'})")
    if hydra_dir is not None:
        write_pointer(hydra_dir / "model_dir.txt", d)
    return d


def _train_es(cfg: DictConfig, d: Path, hydra_dir: Path | None, ckpt: tuple[Path, int] | None) -> Path:
    import torch

    from fipwc_cli.train.es import train_es

    info = train_es(cfg, d, ckpt, progress=bool(cfg.train.progress))
    info = {"agent": cfg.agent.name, "algo": "es", "seed": int(cfg.seed), **info, "device": "cpu",
            "torch": torch.__version__}
    write_json(d / "train_info.json", info)
    return _publish(d, hydra_dir, x_label="ES generations")


def load_info(d: Path) -> dict:
    return json.loads((d / "train_info.json").read_text())
