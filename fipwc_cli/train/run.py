"""``fipwc train``: a real SB3 training loop on ``fipwc/FIPWC-v0``.

The run folder is ``<train.out_dir>/<agent.name>-seed<seed>`` and holds::

    config.yaml           resolved config of the run
    model.zip             final model;  best_model.zip: best periodic evaluation
    checkpoints/          ckpt_<steps>_steps.zip + replay buffers (for --resume)
    evaluations.csv       periodic evaluation on fixed seeds (batch MC engine, paper reward)
    monitor-*.csv         training episodes (rewards as shaped by the training aids)
    progress.csv, tb/     SB3 logs (CSV and TensorBoard)
    learning_curve.png    evaluation and training curves
    train_info.json       wall time, steps per second, versions

Training episodes redraw the plant and the disturbances at every reset, as in
the paper. Evaluation always uses the paper's reward and divergence rule.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli import logs
from fipwc_cli.errors import ConfigError
from fipwc_cli.results.store import atomic_write, write_json, write_text
from fipwc_cli.train.algos import trainer_class
from fipwc_cli.train.checks import check_train_config, resolve_device
from fipwc_cli.train.sb3_model import make_model

CKPT = re.compile(r"ckpt_(\d+)_steps\.zip$")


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
                           action_penalty=float(aids.action_penalty), variants=list(cfg.agent.scenarios),
                           monitor=d / "monitor-0.csv")
    return DummyVecEnv([make_env(cfg, d, i) for i in range(int(cfg.train.n_envs))])


def mc_eval_callback(cfg: DictConfig, d: Path, total: int):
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
            self.best = best_so_far(csv)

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
            mean, med = append_evaluation(csv, self.num_timesteps, reward, div, means)
            self.logger.record("eval/mean_reward", mean)
            self.logger.record("eval/median_reward", med)
            self.logger.record("eval/diverged", int(div.sum()))
            if mean > self.best:
                self.best = mean
                self.model.save(d / "best_model.tmp.zip")
                (d / "best_model.tmp.zip").replace(d / "best_model.zip")
            return mean

    return _CB()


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
    """Refuse, before anything is written, a device that is not there or an existing run that was not
    meant to be replaced (one-line :class:`ConfigError`)."""
    resolve_device(cfg.train.device)
    d = run_dir(cfg)
    if d.exists() and any(d.iterdir()) and not (cfg.train.overwrite or cfg.train.resume):
        raise ConfigError(f"run folder {d} exists: use --resume to continue it or --overwrite to replace it")


def latest_checkpoint(d: Path) -> tuple[Path, int] | None:
    found = [(p, int(m.group(1))) for p in (d / "checkpoints").glob("ckpt_*_steps.zip")
             if (m := CKPT.search(p.name))]
    return max(found, key=lambda t: t[1]) if found else None


def save_checkpoint(model, d: Path, steps: int) -> Path:
    ck = d / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    # Buffer first, model last: a checkpoint is only "there" once its model zip exists.
    model.save_replay_buffer(ck / f"ckpt_replay_buffer_{steps}_steps.pkl")
    tmp = ck / f"ckpt_{steps}_steps.tmp.zip"
    model.save(tmp)
    final = ck / f"ckpt_{steps}_steps.zip"
    tmp.replace(final)
    return final


def _restore_noise(model, steps: int, n_envs: int) -> None:
    from fipwc_cli.train.noise import AnnealedOUActionNoise

    noise = getattr(model, "action_noise", None)
    for n in getattr(noise, "noises", [noise]):
        if isinstance(n, AnnealedOUActionNoise):
            n.calls = steps // n_envs


def train(cfg: DictConfig, hydra_dir: Path | None = None) -> Path:
    """Train ``cfg.agent`` and return the run folder (see module docstring)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    check_train_config(cfg)
    if int(cfg.train.torch_threads) > 0:
        torch.set_num_threads(int(cfg.train.torch_threads))
    d = run_dir(cfg)
    total = int(cfg.agent.total_timesteps)
    n_envs = int(cfg.train.n_envs)
    if cfg.agent.algo == "es":
        from fipwc_cli.train.es import CHECKPOINT

        es_state = d / "checkpoints" / CHECKPOINT
        ckpt = (es_state, 0) if cfg.train.resume and es_state.is_file() else None
    else:
        ckpt = latest_checkpoint(d) if cfg.train.resume else None
    check_run_folder(cfg)
    if cfg.train.resume and ckpt is None:
        logs.info(f"No checkpoint in {d}/checkpoints; starting a fresh run.")
    if ckpt is None and d.exists() and any(d.iterdir()):
        shutil.rmtree(d)  # asked for (--overwrite, or --resume with nothing to resume from)
    d.mkdir(parents=True, exist_ok=True)
    write_text(d / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.agent.algo == "es":
        return _train_es(cfg, d, hydra_dir)
    env = make_vec_env(cfg, d)
    tb = str(d / "tb") if cfg.train.tensorboard else None
    if ckpt is None:
        model = make_model(cfg, env, tb)
        done = 0
    else:
        path, done = ckpt
        model = trainer_class(cfg.agent.algo).load(path, env=env, device=resolve_device(cfg.train.device),
                                                tensorboard_log=tb)
        buf = path.with_name(f"ckpt_replay_buffer_{done}_steps.pkl")
        if buf.exists():
            model.load_replay_buffer(buf)
        _restore_noise(model, done, n_envs)
        logs.info(f"Resuming {d.name} from {done:,} of {total:,} decisions (logs are appended to).")
    model.set_logger(make_logger(d, bool(tb)))
    evalcb = mc_eval_callback(cfg, d, total)
    ckcb = CheckpointCallback(save_freq=max(1, int(cfg.train.checkpoint_freq) // n_envs),
                              save_path=str(d / "checkpoints"), name_prefix="ckpt", save_replay_buffer=True)
    t0 = time.perf_counter()
    remaining = max(0, total - done)
    try:
        if remaining:
            model.learn(total_timesteps=remaining, reset_num_timesteps=ckpt is None,
                        callback=CallbackList([evalcb, ckcb, progress_callback(total, bool(cfg.train.progress))]),
                        tb_log_name="run")
    except KeyboardInterrupt:
        steps = int(model.num_timesteps)
        save_checkpoint(model, d, steps)
        from fipwc_cli.errors import Interrupted

        raise Interrupted(f"training interrupted at {steps:,} decisions; checkpoint saved in {d / 'checkpoints'}; "
                               f"to continue, rerun the same command with --resume") from None
    wall = time.perf_counter() - t0
    if remaining:
        evalcb.evaluate()  # the final model, after its last update
    model.save(d / "model.tmp.zip")
    (d / "model.tmp.zip").replace(d / "model.zip")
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


def _train_es(cfg: DictConfig, d: Path, hydra_dir: Path | None) -> Path:
    import torch

    from fipwc_cli.train.es import train_es

    info = train_es(cfg, d, resume=bool(cfg.train.resume), progress=bool(cfg.train.progress))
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
