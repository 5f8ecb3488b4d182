"""One objective per target: what a trial is and the number it scores.

* ``pd``, ``nonlinear`` (:class:`ControllerObjective`): the trial's values replace the controller's
  gains in the composed config; the controller is built from it exactly as ``fipwc mc`` builds it and
  scored on runs ``0..tune.runs-1`` of tuning seed ``tune.seed`` in each variant of ``tune.scenarios``
  (``paper``: the composed disturbances; ``no_zdot``: the same without d_ż). The runs' random draws are
  made once and shared by every trial (common random numbers: trials differ only by their gains).
  ``tune.objective=mean`` maximises the mean reward over the variants (the number Table 1 reports);
  ``tune.objective=paper`` (pd only) minimises the log-ratio fit to the paper's PD rows, ``J`` of
  :mod:`fipwc_cli.tune.pd_paper_fit`.
* ``es``, ``ddpg`` (:class:`TrainingObjective`): the trial's values replace agent hyper-parameters;
  ``fipwc train``'s own loop trains the agent in the trial's folder, in segments (ES: ``agent.es.eval_every``
  generations; DDPG: ``train.eval_freq`` transitions), each resumed from the last one's checkpoint. After
  each segment the trial reports the segment's validation mean (``train.eval_runs`` runs of validation
  seed ``train.eval_seed``, both training scenarios) and the pruner may stop it. A trial that is not
  pruned scores its ``best_model.zip`` like a controller target, on the tuning seed.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from fipwc_cli.tune import CONTROLLER_TARGETS
from fipwc_cli.tune.space import Param, apply, suggest


def direction(cfg: DictConfig) -> str:
    """``minimize`` for the paper fit (a loss), else ``maximize`` (a reward)."""
    return "minimize" if cfg.tune.objective == "paper" else "maximize"


class Scorer:
    """Scores a controller on the tuning runs: the mean reward over ``tune.scenarios`` (or the paper fit)."""

    def __init__(self, cfg: DictConfig) -> None:
        from fipwc_cli.builders import scenario_from_cfg
        from fipwc_cli.disturbances import draw_runs
        from fipwc_cli.sim.scenario import variant

        self.cfg = cfg
        self.sc = scenario_from_cfg(cfg)
        self.names = [str(n) for n in cfg.tune.scenarios]
        self.scs = [variant(self.sc, n) for n in self.names]
        self.seed = int(cfg.tune.seed)
        self.runs = np.arange(int(cfg.tune.runs))
        self.draws = draw_runs(self.seed, self.runs, self.sc.sim.steps)

    def score(self, ctrl) -> tuple[float, dict[str, float]]:
        """(objective value, per-scenario mean/median/std) of ``ctrl`` on the tuning runs."""
        from fipwc_cli.sim.batch import rollout

        stats, attrs = {}, {}
        for name, sc in zip(self.names, self.scs, strict=True):
            r = rollout(ctrl, sc, self.seed, self.runs, draws=self.draws).reward
            stats[name] = (float(r.mean()), float(r.std(ddof=1)) if len(r) > 1 else 0.0)
            attrs.update({f"mean_{name}": stats[name][0], f"median_{name}": float(np.median(r)),
                          f"std_{name}": stats[name][1]})
        if self.cfg.tune.objective == "paper":
            from fipwc_cli.tune.pd_paper_fit import fit_loss, paper_target, residuals

            return fit_loss(residuals(stats, paper_target())), attrs
        return float(np.mean([m for m, _ in stats.values()])), attrs


class ControllerObjective:
    """``trial → objective`` for the controller targets (module docstring)."""

    def __init__(self, cfg: DictConfig, params: list[Param]) -> None:
        self.cfg, self.params = cfg, params
        self.scorer = Scorer(cfg)

    def evaluate(self, values: dict[str, Any]) -> tuple[float, dict[str, float]]:
        from fipwc_cli.builders import controller_from_cfg

        c = apply(self.cfg, values)
        return self.scorer.score(controller_from_cfg(c, self.scorer.sc))

    def __call__(self, trial) -> float:
        v, attrs = self.evaluate(suggest(trial, self.params))
        for k, a in attrs.items():
            trial.set_user_attr(k, a)
        return v


def segments(cfg: DictConfig) -> tuple[str, list[int]]:
    """(config key of the training length, the segment ends) of a training target's trial."""
    if cfg.agent.algo == "es":
        from fipwc_cli.train.es import es_settings

        s = es_settings(cfg)
        total, seg = int(s["generations"]), int(s["eval_every"])
        key = "agent.es.generations"
    else:
        total = int(cfg.agent.total_timesteps)
        n = int(cfg.train.n_envs)
        # A whole number of vector steps, so that each segment's checkpoint falls exactly at its end.
        seg = max(1, int(cfg.train.eval_freq) // n) * n
        key = "agent.total_timesteps"
    ends = [*range(seg, total, seg), total]
    return key, ends


class TrainingObjective:
    """``trial → objective`` for the training targets (module docstring); the trial's run folder is
    ``<trials_dir>/<number>/<agent>-seed<seed>/``, its training output ``<trials_dir>/<number>/train.log``."""

    def __init__(self, cfg: DictConfig, params: list[Param], trials_dir: Path) -> None:
        self.cfg, self.params, self.trials_dir = cfg, params, Path(trials_dir)
        self.scorer = Scorer(cfg)

    def __call__(self, trial) -> float:
        import optuna
        import pandas as pd

        from fipwc_cli.controllers.policy import load_policy_controller
        from fipwc_cli.train.checks import check_train_config
        from fipwc_cli.train.run import run_dir, train

        c = apply(self.cfg, suggest(trial, self.params))
        tdir = self.trials_dir / f"{trial.number:04d}"
        c.train.out_dir = str(tdir)
        c.train.progress = False
        c.train.overwrite = False
        check_train_config(c)
        key, ends = segments(c)
        d = run_dir(c)
        trial.set_user_attr("run_dir", str(d))
        tdir.mkdir(parents=True, exist_ok=True)
        try:
            for i, end in enumerate(ends):
                cs = apply(c, {key: end, "train.resume": i > 0})
                if c.agent.algo != "es":
                    cs.train.checkpoint_freq = ends[0]
                with _trial_log(tdir / "train.log"):
                    train(cs)
                _keep_last_checkpoint(d)
                ev = pd.read_csv(d / "evaluations.csv").iloc[-1]
                trial.report(float(ev["mean"]), end)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"validation mean {float(ev['mean']):.2f} at {end}")
        finally:
            # The resume state is only needed between segments; models and logs stay.
            shutil.rmtree(d / "checkpoints", ignore_errors=True)
        from fipwc_cli.builders import build_base_law

        sc = self.scorer.sc
        v, attrs = self.scorer.score(load_policy_controller(str(d / "best_model.zip"), sc.sim, sc.reward,
                                                            build_base=lambda c: build_base_law(c, sc)))
        for k, a in attrs.items():
            trial.set_user_attr(k, a)
        return v


@contextlib.contextmanager
def _trial_log(path: Path):
    """Training's prints and ``fipwc`` log lines go to the trial's log, not to the tuning console."""
    import logging

    logger = logging.getLogger("fipwc")
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        with path.open("a") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
        handler.close()


def _keep_last_checkpoint(d: Path) -> None:
    """Delete all but the newest checkpoint (a replay buffer each: tens of MB)."""
    from fipwc_cli.train.checkpoints import prune

    prune(d, 1)


def make_objective(cfg: DictConfig, params: list[Param], study_dir: Path):
    if cfg.tune.target in CONTROLLER_TARGETS:
        return ControllerObjective(cfg, params)
    return TrainingObjective(cfg, params, study_dir / "trials")
