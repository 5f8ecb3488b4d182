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
the paper. Evaluation always uses the paper's reward and divergence rule.

Faults (README "Robustness"): one process trains a run folder at a time (a second is refused, naming the
first's pid). A checkpoint is written every ``train.checkpoint_freq`` decisions and at the end of training
(``train.keep_checkpoints`` are kept). SIGINT and SIGTERM stop the run after the current step with a checkpoint,
whatever disposition was inherited (``nohup``). ``--resume`` continues from the newest checkpoint, restoring the
logs as they were then; without a checkpoint, or on a finished run whose target is not larger, it is refused.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli import logs
from fipwc_cli.errors import ConfigError, Interrupted
from fipwc_cli.results import lock
from fipwc_cli.results.store import atomic_write, write_json, write_text
from fipwc_cli.train import checkpoints
from fipwc_cli.train.algos import trainer_class
from fipwc_cli.train.checks import check_train_config, resolve_device
from fipwc_cli.train.sb3_model import make_model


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


def mc_eval_callback(cfg: DictConfig, d: Path, total: int, best: float | None = None):
    """An SB3 callback that evaluates the current actor with the batch MC engine on fixed seeds."""
    from stable_baselines3.common.callbacks import BaseCallback

    from fipwc_cli.builders import policy_from_model, scenario_from_cfg
    from fipwc_cli.train.evaluation import append_evaluation, best_so_far, score, write_baselines

    sc = scenario_from_cfg(cfg)
    freq = int(cfg.train.eval_freq)
    csv = d / "evaluations.csv"

    class _CB(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = freq
            self.best = best_so_far(csv) if best is None else best
            self.best_step = None

        def _on_training_start(self) -> None:
            self.next_eval = (self.num_timesteps // freq + 1) * freq
            write_baselines(cfg, sc, d)

        def _on_step(self) -> bool:
            # The last evaluation runs after training's final update (in train()), not here.
            if self.next_eval <= self.num_timesteps < total:
                self.next_eval += freq
                self.evaluate()
            return True

        def evaluate(self) -> float:
            ctrl = policy_from_model(self.model, sc)
            reward, div, means = score(ctrl, cfg, sc)
            self.model.policy.set_training_mode(False)
            mean = float(reward.mean())
            if mean > self.best:  # the best model first, then the row naming it (a checkpoint holds both)
                self.best, self.best_step = mean, int(self.num_timesteps)
                atomic_write(d / "best_model.zip", lambda p: self.model.save(p))
            mean, med = append_evaluation(csv, self.num_timesteps, reward, div, means)
            # progress.csv gets them at SB3's next dump; TensorBoard gets them now, at the true transition
            # count (SB3's own dump would stamp them with its log step, and the final one would never come).
            self.logger.record("eval/mean_reward", mean, exclude="tensorboard")
            self.logger.record("eval/median_reward", med, exclude="tensorboard")
            self.logger.record("eval/diverged", int(div.sum()), exclude="tensorboard")
            if cfg.train.tensorboard:
                write_eval_scalars(d, int(self.num_timesteps),
                                   {"mean_reward": mean, "median_reward": med, "diverged": int(div.sum()),
                                    **{f"mean_reward/{k}": v for k, v in means.items()}})
            return mean

    return _CB()


def write_eval_scalars(d: Path, step: int, values: dict[str, float]) -> None:
    """One TensorBoard scalar ``eval/<key>`` per value at ``step`` (transitions), written and flushed now into
    the run folder's event files (beside SB3's own), so every evaluation, the final one included, is there."""
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(log_dir=str(d), filename_suffix=".eval") as w:
        for k, v in values.items():
            w.add_scalar(f"eval/{k}", float(v), global_step=step)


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


def progress_callback(total: int, enabled: bool):
    """A bar over the whole run's decisions (a resumed run starts where it stopped, not at 0), with the
    same progress as log lines in Hydra's log file (and on the console when not on a terminal)."""
    from contextlib import ExitStack

    from stable_baselines3.common.callbacks import BaseCallback

    from fipwc_cli.progress import progress_bar

    class _Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.stack = ExitStack()
            self.advance = self.stack.enter_context(progress_bar("training", total, enabled, unit="decisions"))
            self.advance(int(self.model.num_timesteps))

        def _on_step(self) -> bool:
            self.advance(int(self.training_env.num_envs))
            return True

        def _on_training_end(self) -> None:
            self.stack.close()

    return _Progress()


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


def save_checkpoint(model, d: Path, steps: int, keep: int = 2, best: float | None = None,
                    best_step: int | None = None) -> Path:
    """Checkpoint ``ckpt_<steps>``: model and replay buffer (and the run's logs) in one atomic folder."""
    def write(tmp: Path) -> None:
        model.save(tmp / "model.zip")
        if hasattr(model, "save_replay_buffer"):
            model.save_replay_buffer(tmp / "replay_buffer.pkl")

    return checkpoints.save(d, steps, write, {"best": _num(best), "best_step": best_step}, keep)


def _num(v: float | None) -> float | None:
    import math

    return None if v is None or not math.isfinite(v) else float(v)


def checkpoint_callback(cfg: DictConfig, d: Path, evalcb, flag):
    """Every ``train.checkpoint_freq`` decisions a checkpoint; a SIGINT/SIGTERM flag stops ``learn``."""
    from stable_baselines3.common.callbacks import BaseCallback

    freq, keep = int(cfg.train.checkpoint_freq), int(cfg.train.keep_checkpoints)

    class _CK(BaseCallback):
        def _on_training_start(self) -> None:
            self.next = (self.num_timesteps // freq + 1) * freq

        def _on_step(self) -> bool:
            if flag:
                return False
            if self.num_timesteps >= self.next:
                self.next = (self.num_timesteps // freq + 1) * freq
                save_checkpoint(self.model, d, int(self.num_timesteps), keep, evalcb.best, evalcb.best_step)
            return True

    return _CK()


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
    from stable_baselines3.common.callbacks import CallbackList

    from fipwc_cli.train.signals import stop_on_signals

    if int(cfg.train.torch_threads) > 0:
        torch.set_num_threads(int(cfg.train.torch_threads))
    total = int(cfg.agent.total_timesteps)
    n_envs = int(cfg.train.n_envs)
    keep = int(cfg.train.keep_checkpoints)
    ckpt = checkpoints.latest(d) if cfg.train.resume else None
    if ckpt is None:
        _empty(d)  # asked for (--overwrite), or a new run
        state = {}
    else:
        for p in (d / checkpoints.FOLDER).glob(".ckpt_*"):  # a killed run's half-written checkpoint
            shutil.rmtree(p, ignore_errors=True)
        checkpoints.restore_run_files(d, ckpt[0])  # the logs as they were at the checkpoint: no duplicate rows
        state = checkpoints.read_state(ckpt[0])
    write_text(d / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.agent.algo == "es":
        return _train_es(cfg, d, hydra_dir, ckpt)
    env = make_vec_env(cfg, d)
    tb = str(d / "tb") if cfg.train.tensorboard else None
    if ckpt is None:
        model = make_model(cfg, env, tb)
        done = 0
    else:
        path, done = ckpt
        model = trainer_class(cfg.agent.algo).load(path / "model.zip", env=env,
                                                   device=resolve_device(cfg.train.device), tensorboard_log=tb)
        if (path / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(path / "replay_buffer.pkl")
        _restore_noise(model, done, n_envs)
        logs.info(f"Resuming {d.name} from {done:,} of {total:,} decisions (logs are appended to).")
    model.set_logger(make_logger(d, bool(tb)))
    best = state.get("best")
    evalcb = mc_eval_callback(cfg, d, total, best=-float("inf") if ckpt is not None and best is None else best)
    evalcb.best_step = state.get("best_step")
    t0 = time.perf_counter()
    remaining = max(0, total - done)
    with stop_on_signals("the current step") as flag:
        try:
            if remaining:
                model.learn(total_timesteps=remaining, reset_num_timesteps=ckpt is None,
                            callback=CallbackList([evalcb, checkpoint_callback(cfg, d, evalcb, flag),
                                                   progress_callback(total, bool(cfg.train.progress))]),
                            tb_log_name="run")
        except KeyboardInterrupt:
            flag.signum = 2
        if flag:
            steps = int(model.num_timesteps)
            save_checkpoint(model, d, steps, keep, evalcb.best, evalcb.best_step)
            raise Interrupted(f"training stopped by {flag.name} at {steps:,} decisions; checkpoint saved in "
                              f"{d / 'checkpoints'}; to continue, rerun the same command with --resume") from None
    wall = time.perf_counter() - t0
    if remaining:
        evalcb.evaluate()  # the final model, after its last update
    # The end of training leaves a checkpoint too, so --resume with a larger target extends a finished run.
    final = save_checkpoint(model, d, int(model.num_timesteps), keep, evalcb.best, evalcb.best_step)
    checkpoints.publish(final / "model.zip", d / "model.zip")
    if not (d / "best_model.zip").exists():
        shutil.copyfile(d / "model.zip", d / "best_model.zip")
    # A resumed run adds its wall time to the earlier sessions' (the file is rewritten at every end).
    prev = load_info(d) if done and (d / "train_info.json").exists() else {}
    info = {"agent": cfg.agent.name, "algo": cfg.agent.algo, "seed": int(cfg.seed), "total_timesteps": total,
            "resumed_from": done, "wall_seconds": round(float(prev.get("wall_seconds") or 0.0) + wall, 2),
            "wall_seconds_this_session": round(wall, 2),
            "steps_per_second": round(remaining / wall, 1) if remaining and wall > 0 else None,
            "n_envs": n_envs, "device": str(model.device), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads()}
    write_json(d / "train_info.json", info)
    from fipwc_cli.report.figures import learning_curve

    learning_curve(d, d / "learning_curve.png")
    logs.info(f"Model written to {d / 'model.zip'} (best evaluation: {d / 'best_model.zip'})")
    if hydra_dir is not None:
        atomic_write(hydra_dir / "model_dir.txt", lambda p: p.write_text(str(d.resolve()) + "\n"))
    return d


def _train_es(cfg: DictConfig, d: Path, hydra_dir: Path | None, ckpt: tuple[Path, int] | None) -> Path:
    import torch

    from fipwc_cli.train.es import train_es

    info = train_es(cfg, d, ckpt, progress=bool(cfg.train.progress))
    info = {"agent": cfg.agent.name, "algo": "es", "seed": int(cfg.seed), **info, "device": "cpu",
            "torch": torch.__version__}
    write_json(d / "train_info.json", info)
    from fipwc_cli.report.figures import learning_curve

    learning_curve(d, d / "learning_curve.png", x_label="ES generations")
    logs.info(f"Model written to {d / 'model.zip'} (best evaluation: {d / 'best_model.zip'})")
    if hydra_dir is not None:
        atomic_write(hydra_dir / "model_dir.txt", lambda p: p.write_text(str(d.resolve()) + "\n"))
    return d


def load_info(d: Path) -> dict:
    return json.loads((d / "train_info.json").read_text())
