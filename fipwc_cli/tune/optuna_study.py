"""Create or continue an Optuna study and run its trials: ``fipwc tune TARGET`` (:func:`run_tune`).

* The study is ``tune.name`` in storage ``tune.storage`` (:mod:`.storage`); rerunning the same command
  loads it and adds ``tune.trials`` trials. The study records what its values mean (target, objective,
  tuning seed and runs, scenario, search space, agent): a rerun with a different setting is refused
  instead of mixing incomparable values.
* ``tune.n_jobs`` worker processes share the study (the trials are split between them); so do separate
  commands on one storage (``-m tune.worker=0,1 hydra/launcher=joblib``). Each worker's sampler is
  seeded by (tuning seed, worker, trials already in the study), so reruns and workers do not repeat
  each other's random start-up points.
* Ctrl-C lets the running trial finish, then stops: every trial in the storage is then complete,
  pruned or failed (none is left running), and the results so far are written. A second Ctrl-C aborts
  the running trial (Optuna marks it failed).
* A trial whose process was killed stops sending its heartbeat (:mod:`.storage`); it is failed when a later
  trial starts, and re-queued with the same parameters. The baseline trial (the configured values,
  ``tune.enqueue_current``) is re-queued at every start until it is complete: :mod:`.results` writes no
  preset before the baseline is scored, so a preset never loses to the shipped values unsaid.
* Samplers are reseeded per trial from (tuning seed, worker, trial number); trial numbers are unique in the
  storage, so two processes with the same ``tune.worker`` never draw the same random points.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fipwc_cli.errors import ConfigError
from fipwc_cli.results.code_version import code_version
from fipwc_cli.results.identity import without_presentation
from fipwc_cli.tune import CONTROLLER_TARGETS
from fipwc_cli.tune.results import BASELINE, is_baseline
from fipwc_cli.tune.space import Param, current, load_space


def identity(cfg: DictConfig, params: list[Param]) -> dict:
    """What a study's values depend on: trials with a different identity are not comparable. A preset's name
    is not part of it (:func:`~fipwc_cli.results.identity.without_presentation`, as for a Monte Carlo study)."""
    keys = ["plant", "disturbance", "uncertainty", "sim"]
    if cfg.tune.target not in CONTROLLER_TARGETS:
        keys += ["agent", "seed"]
    c = OmegaConf.to_container(cfg, resolve=True)
    t = c["tune"]
    # the code that scores the trials (results/code_version.py): trials of two versions would not compare either
    ident = {"code": code_version(), "target": t["target"], "objective": t["objective"], "tuning_seed": t["seed"],
             "runs": t["runs"],
             "scenarios": t["scenarios"], "space": t["space"], **{k: c[k] for k in keys},
             **({"train": {k: c["train"][k] for k in ("eval_runs", "eval_seed", "eval_freq", "n_envs")}}
                if cfg.tune.target not in CONTROLLER_TARGETS else {})}
    return without_presentation(ident)


def load_or_create(cfg: DictConfig, storage, params: list[Param]):
    """The study ``tune.name`` in ``storage``, created if new; a :class:`ConfigError` if it was made with
    a different setting."""
    import optuna

    from fipwc_cli.tune.objective import direction

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # one line per trial from _progress instead
    name = str(cfg.tune.name)
    ident = identity(cfg, params)
    study = optuna.create_study(storage=storage, study_name=name, direction=direction(cfg), load_if_exists=True)
    old = study.user_attrs.get("identity")
    if old is None:
        study.set_user_attr("identity", ident)
    elif (old := without_presentation(old)) != ident:  # a study made before the names were dropped keeps going
        diff = sorted(k for k in set(old) | set(ident) if old.get(k) != ident.get(k))
        from fipwc_cli.tune.storage import shown, storage_url

        raise ConfigError(f"study {name!r} in {shown(storage_url(cfg))} was tuned with a "
                          f"different {', '.join(diff)}; its values would not compare: pass tune.name=NEW for a "
                          f"new study (or the old setting to continue it)")
    if study.direction.name.lower() != direction(cfg):
        raise ConfigError(f"study {name!r} was created to {study.direction.name.lower()}, this objective needs "
                          f"{direction(cfg)}; pass tune.name=NEW")
    return study


def queue_baseline(study, base: dict | None) -> str | None:
    """Enqueue the baseline unless it is complete (or pruned), queued or running; returns what was done."""
    import optuna

    if base is None:
        return None
    S = optuna.trial.TrialState
    states = [t.state for t in study.get_trials(deepcopy=False) if is_baseline(t, base)]
    if any(st in (S.COMPLETE, S.PRUNED, S.WAITING, S.RUNNING) for st in states):
        return None
    if states.count(S.FAIL) >= 3:
        return f"the baseline trial failed {states.count(S.FAIL)} times; not re-queued"
    study.enqueue_trial(base, user_attrs={BASELINE: True})  # the baseline a result must beat
    return "re-queued the baseline trial (the configured values), which is not complete" if states else "queued"


def _seed(t, worker: int, number: int) -> int:
    return int(np.random.SeedSequence([int(t.seed), int(worker), int(number)]).generate_state(1)[0])


def make_sampler(cfg: DictConfig, worker: int, n_existing: int):
    """The sampler of ``tune.sampler``, reseeded before each trial from (seed, worker, trial number)."""
    import warnings

    import optuna
    from optuna.samplers._lazy_random_state import LazyRandomState

    t = cfg.tune
    seed = _seed(t, worker, n_existing)

    def reseed(sampler, trial) -> None:
        s = _seed(t, worker, trial.number)
        sampler._rng = LazyRandomState(s)
        inner = getattr(sampler, "_random_sampler", None)
        if inner is not None:
            inner._rng = LazyRandomState(s + 1)

    if t.sampler == "random":
        class _Random(optuna.samplers.RandomSampler):
            def before_trial(self, study, trial):
                reseed(self, trial)
                super().before_trial(study, trial)

        return _Random(seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)

        class _TPE(optuna.samplers.TPESampler):
            def before_trial(self, study, trial):
                reseed(self, trial)
                super().before_trial(study, trial)

        # multivariate: gains act together (a PD's φ and φ̇ gains are not independent choices).
        return _TPE(seed=seed, n_startup_trials=int(t.startup_trials), multivariate=True)


def make_pruner(cfg: DictConfig):
    import optuna

    t = cfg.tune
    if t.pruner == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=int(t.get("pruner_startup_trials", 5)),
                                           n_warmup_steps=int(t.get("pruner_warmup_steps", 0)))
    if t.pruner == "halving":
        return optuna.pruners.SuccessiveHalvingPruner()
    if t.pruner == "threshold":
        return optuna.pruners.ThresholdPruner(lower=float(t.pruner_threshold))
    return optuna.pruners.NopPruner()


class GracefulStop:
    """Ctrl-C (SIGINT) sets a flag that stops the study after the running trial; a second one aborts."""

    def __init__(self, event=None) -> None:
        self.event = event  # a multiprocessing Event shared with worker processes, or None
        self.requested = False
        self._prev = None

    def __enter__(self) -> GracefulStop:
        if threading.current_thread() is threading.main_thread():
            self._prev = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)

    def _handler(self, signum, frame) -> None:
        self.requested = True
        if self.event is not None:
            self.event.set()
        print("\nCtrl-C: finishing the running trial, then stopping (Ctrl-C again aborts it)", file=sys.stderr,
              flush=True)
        signal.signal(signal.SIGINT, self._prev or signal.default_int_handler)

    @property
    def stop(self) -> bool:
        return self.requested or (self.event is not None and self.event.is_set())

    def callback(self, study, trial) -> None:
        if self.stop:
            study.stop()


def _progress(study, trial) -> None:
    """One line per finished trial."""
    import optuna

    S = optuna.trial.TrialState
    try:
        best = study.best_trial
        tail = f"best {best.value:,.4g} (trial {best.number})"
    except ValueError:
        tail = "no complete trial yet"
    if trial.state == S.COMPLETE:
        what = f"{trial.value:,.4g}"
    elif trial.state == S.PRUNED:
        last = trial.last_step
        what = f"pruned at {last}" if last is not None else "pruned"
    else:
        what = trial.state.name.lower()
    secs = trial.user_attrs.get("seconds")  # Nelder-Mead trials are stored once finished: they carry their time
    if secs is None and trial.datetime_complete and trial.datetime_start:
        secs = (trial.datetime_complete - trial.datetime_start).total_seconds()
    print(f"trial {trial.number}: {what} [{secs or 0.0:.1f} s]; {tail}", flush=True)


def optimize(cfg: DictConfig, study, params: list[Param], n_trials: int, worker: int, stop: GracefulStop,
             study_dir: Path) -> None:
    """Run ``n_trials`` trials of this worker on ``study`` (or fewer after Ctrl-C)."""

    from fipwc_cli.tune.objective import make_objective

    inner = make_objective(cfg, params, study_dir)

    def objective(trial):
        trial.set_user_attr("worker", worker)  # which process ran it (a launcher job's tune.worker)
        return inner(trial)

    if cfg.tune.sampler == "nelder_mead":
        return nelder_mead(cfg, study, objective, params, n_trials, stop)
    study.sampler = make_sampler(cfg, worker, len(study.trials))
    study.pruner = make_pruner(cfg)
    study.optimize(objective, n_trials=n_trials, callbacks=[_progress, stop.callback])


def nelder_mead(cfg: DictConfig, study, objective, params: list[Param], n_trials: int, stop: GracefulStop) -> None:
    """``tune.sampler=nelder_mead``: scipy's Nelder-Mead (the old ``tune_pd`` script's search) over the space, every
    evaluation stored as a trial; it starts from the study's best trial, else the configured values, else
    the middle of the space, with an initial simplex edge of 10% of each range, and restarts from the best
    point until ``n_trials`` evaluations are spent."""
    import optuna
    from scipy.optimize import minimize

    sign = -1.0 if study.direction == optuna.study.StudyDirection.MAXIMIZE else 1.0
    dists = {p.name: p.distribution() for p in params}
    done = 0

    class _Spent(Exception):
        pass

    def f(x: np.ndarray) -> float:
        nonlocal done
        if done >= n_trials or stop.stop:
            raise _Spent
        values = {p.name: p.clip(v) for p, v in zip(params, x, strict=True)}
        fixed = optuna.trial.FixedTrial(values, number=len(study.trials))
        t0 = time.perf_counter()
        v = objective(fixed)
        # A finished trial is added in one transaction: no other worker can take it over half-way.
        frozen = optuna.trial.create_trial(params=values, distributions=dists, value=v,
                                           user_attrs={**fixed.user_attrs,
                                                       "seconds": round(time.perf_counter() - t0, 3)})
        study.add_trial(frozen)
        done += 1
        _progress(study, study.trials[-1])
        return sign * v

    while done < n_trials and not stop.stop:
        try:
            start = study.best_trial.params
        except ValueError:
            start = current(cfg, params) or {p.name: 0.5 * (p.low + p.high) for p in params}
        x0 = np.array([float(start[p.name]) for p in params])
        edge = 0.1 * np.array([p.high - p.low for p in params])
        try:
            minimize(f, x0, method="Nelder-Mead", options={"maxfev": n_trials - done, "xatol": 1e-3, "fatol": 1e-3,
                                                            "initial_simplex": x0 + np.vstack([np.zeros(len(x0)),
                                                                                               np.diag(edge)])})
        except _Spent:
            break


def _worker(cfg_yaml: str, n_trials: int, worker: int, url: str, study_dir: str, event, threads: int) -> None:
    """A worker process (``tune.n_jobs`` > 1): loads the study and runs its share of the trials."""
    import os

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent relays Ctrl-C through ``event``
    os.environ["FIPWC_THREADS"] = str(threads)
    cfg = OmegaConf.create(cfg_yaml)
    from fipwc_cli.threads import configure_threads
    from fipwc_cli.tune.storage import open_storage

    cfg.threads = threads
    configure_threads(cfg)
    params = load_space(cfg)
    study = load_or_create(cfg, open_storage(url), params)
    optimize(cfg, study, params, n_trials, worker, GracefulStop(event), Path(study_dir))


def run_tune(cfg: DictConfig, hydra_dir: Path | None = None) -> Path:
    """Create or continue the study of ``cfg.tune``, run its trials, write the results; returns the study folder
    ``<tune.out_dir>/<tune.name>/``."""
    import multiprocessing as mp
    import os

    from fipwc_cli.tune.check import check_tune_config
    from fipwc_cli.tune.results import report
    from fipwc_cli.tune.storage import fail_stale_trials, open_storage, shown, storage_url

    check_tune_config(cfg)
    t = cfg.tune
    params = load_space(cfg)
    url = storage_url(cfg)
    study_dir = Path(str(t.out_dir)) / str(t.name)
    study = load_or_create(cfg, open_storage(url), params)
    fail_stale_trials(study)  # trials of killed processes (silent past the grace period, or never heard from)
    n0 = len(study.trials)
    if t.enqueue_current and t.sampler != "nelder_mead" and int(t.worker) == 0:
        done = queue_baseline(study, current(cfg, params))
        if done and done != "queued":
            print(done, flush=True)
    jobs = int(t.n_jobs)
    print(f"Study {t.name!r} in {shown(url)}: {n0} trials so far; {int(t.trials)} more ({t.sampler}, "
          f"{jobs} worker{'s' if jobs > 1 else ''}), {int(t.runs)} runs per scenario of tuning seed {int(t.seed)}",
          flush=True)
    study_dir.mkdir(parents=True, exist_ok=True)
    if jobs == 1:
        with GracefulStop() as stop:
            optimize(cfg, study, params, int(t.trials), int(t.worker), stop, study_dir)
    else:
        ctx = mp.get_context("spawn")
        event = ctx.Event()
        threads = max(1, int(os.environ.get("FIPWC_THREADS") or os.cpu_count() or 1) // jobs)
        share = [int(t.trials) // jobs + (1 if i < int(t.trials) % jobs else 0) for i in range(jobs)]
        yaml = OmegaConf.to_yaml(cfg, resolve=True)
        procs = [ctx.Process(target=_worker, daemon=True,  # a second Ctrl-C ends them with the parent
                             args=(yaml, share[i], int(t.worker) * jobs + i, url, str(study_dir), event, threads))
                 for i in range(jobs) if share[i]]
        with GracefulStop(event):
            for p in procs:
                p.start()
            for p in procs:
                while p.is_alive():
                    p.join(0.2)
        bad = [p.exitcode for p in procs if p.exitcode]
        if bad:
            raise RuntimeError(f"{len(bad)} tuning worker(s) failed (exit codes {bad}); their trials are "
                               f"marked failed in the study")
        study = load_or_create(cfg, open_storage(url), params)
    report(cfg, study, params, study_dir, shown(url))  # printed and written: no password
    return study_dir
