"""The SB3 training callbacks of ``fipwc train`` (as SB3 keeps its own in ``common/callbacks.py``).

:class:`MCEvalCallback` evaluates the actor with the batch MC engine every ``train.eval_freq`` decisions
(:mod:`fipwc_cli.train.evaluation`) and keeps the best model; :class:`CheckpointCallback` writes a checkpoint
every ``train.checkpoint_freq`` decisions (:func:`save_checkpoint`, :mod:`fipwc_cli.train.checkpoints`) and
stops ``learn`` on a SIGINT/SIGTERM flag; :class:`ProgressCallback` is the bar over the run's decisions.
Imported by the training loop only (it imports stable-baselines3).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

from omegaconf import DictConfig
from stable_baselines3.common.callbacks import BaseCallback

from fipwc_cli.results.store import atomic_write
from fipwc_cli.train import checkpoints


class MCEvalCallback(BaseCallback):
    """Evaluates the current actor with the batch MC engine on fixed seeds every ``train.eval_freq`` decisions
    (not at ``total``: the last evaluation runs after training's final update, see :meth:`evaluate`)."""

    def __init__(self, cfg: DictConfig, d: Path, total: int, best: float | None = None) -> None:
        from fipwc_cli.builders import scenario_from_cfg
        from fipwc_cli.train.evaluation import best_so_far

        super().__init__()
        self.cfg, self.d, self.total = cfg, d, total
        self.sc = scenario_from_cfg(cfg)
        self.freq = int(cfg.train.eval_freq)
        self.csv = d / "evaluations.csv"
        self.next_eval = self.freq
        self.best = best_so_far(self.csv) if best is None else best
        self.best_step = None

    def _on_training_start(self) -> None:
        from fipwc_cli.train.evaluation import write_baselines

        self.next_eval = (self.num_timesteps // self.freq + 1) * self.freq
        write_baselines(self.cfg, self.sc, self.d)

    def _on_step(self) -> bool:
        if self.next_eval <= self.num_timesteps < self.total:
            self.next_eval += self.freq
            self.evaluate()
        return True

    def evaluate(self) -> float:
        """Score the model now: a row of evaluations.csv, the best model if it is the best, the logs."""
        from fipwc_cli.builders import policy_from_model
        from fipwc_cli.train.evaluation import append_evaluation, score

        ctrl = policy_from_model(self.model, self.sc)
        reward, div, means = score(ctrl, self.cfg, self.sc)
        self.model.policy.set_training_mode(False)
        mean = float(reward.mean())
        if mean > self.best:  # the best model first, then the row naming it (a checkpoint holds both)
            self.best, self.best_step = mean, int(self.num_timesteps)
            atomic_write(self.d / "best_model.zip", lambda p: self.model.save(p))
        mean, med = append_evaluation(self.csv, self.num_timesteps, reward, div, means)
        # progress.csv gets them at SB3's next dump; TensorBoard gets them now, at the true transition
        # count (SB3's own dump would stamp them with its log step, and the final one would never come).
        self.logger.record("eval/mean_reward", mean, exclude="tensorboard")
        self.logger.record("eval/median_reward", med, exclude="tensorboard")
        self.logger.record("eval/diverged", int(div.sum()), exclude="tensorboard")
        if self.cfg.train.tensorboard:
            write_eval_scalars(self.d, int(self.num_timesteps),
                               {"mean_reward": mean, "median_reward": med, "diverged": int(div.sum()),
                                **{f"mean_reward/{k}": v for k, v in means.items()}})
        return mean


def write_eval_scalars(d: Path, step: int, values: dict[str, float]) -> None:
    """One TensorBoard scalar ``eval/<key>`` per value at ``step`` (transitions), written and flushed now into
    the run folder's event files (beside SB3's own), so every evaluation, the final one included, is there."""
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(log_dir=str(d), filename_suffix=".eval") as w:
        for k, v in values.items():
            w.add_scalar(f"eval/{k}", float(v), global_step=step)


class ProgressCallback(BaseCallback):
    """A bar over the whole run's decisions (a resumed run starts where it stopped, not at 0), with the
    same progress as log lines in Hydra's log file (and on the console when not on a terminal)."""

    def __init__(self, total: int, enabled: bool) -> None:
        super().__init__()
        self.total, self.enabled = total, enabled

    def _on_training_start(self) -> None:
        from fipwc_cli.progress import progress_bar

        self.stack = ExitStack()
        self.advance = self.stack.enter_context(progress_bar("training", self.total, self.enabled,
                                                             unit="decisions"))
        self.advance(int(self.model.num_timesteps))

    def _on_step(self) -> bool:
        self.advance(int(self.training_env.num_envs))
        return True

    def _on_training_end(self) -> None:
        self.stack.close()


class Clock:
    """The run's wall time over its sessions: ``before`` (the earlier sessions', up to the checkpoint resumed
    from) plus this session's since :meth:`start`."""

    def __init__(self, before: float = 0.0) -> None:
        self.before, self.t0 = float(before), time.perf_counter()

    def start(self) -> None:
        self.t0 = time.perf_counter()

    def session(self) -> float:
        return time.perf_counter() - self.t0

    def total(self) -> float:
        return self.before + self.session()


def save_checkpoint(model, d: Path, steps: int, keep: int = 2, best: float | None = None,
                    best_step: int | None = None, wall: float | None = None) -> Path:
    """Checkpoint ``ckpt_<steps>``: model and replay buffer (and the run's logs) in one atomic folder; its
    state.json records the best evaluation so far and the run's wall time."""
    def write(tmp: Path) -> None:
        model.save(tmp / "model.zip")
        if hasattr(model, "save_replay_buffer"):
            model.save_replay_buffer(tmp / "replay_buffer.pkl")

    meta = {"best": _num(best), "best_step": best_step}
    if wall is not None:
        meta["wall_seconds"] = round(wall, 2)
    return checkpoints.save(d, steps, write, meta, keep)


def _num(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


class CheckpointCallback(BaseCallback):
    """Every ``train.checkpoint_freq`` decisions a checkpoint (with ``evalcb``'s best so far and ``wall()``, the
    run's wall time); a SIGINT/SIGTERM ``flag`` stops ``learn``."""

    def __init__(self, cfg: DictConfig, d: Path, evalcb: MCEvalCallback, flag, wall: Callable[[], float]) -> None:
        super().__init__()
        self.d, self.evalcb, self.flag, self.wall = d, evalcb, flag, wall
        self.freq, self.keep = int(cfg.train.checkpoint_freq), int(cfg.train.keep_checkpoints)

    def _on_training_start(self) -> None:
        self.next = (self.num_timesteps // self.freq + 1) * self.freq

    def _on_step(self) -> bool:
        if self.flag:
            return False
        if self.num_timesteps >= self.next:
            self.next = (self.num_timesteps // self.freq + 1) * self.freq
            save_checkpoint(self.model, self.d, int(self.num_timesteps), self.keep, self.evalcb.best,
                            self.evalcb.best_step, self.wall())
        return True
