"""Fault injection on `fipwc tune` (docs/reliability.md): a trial left RUNNING by a killed process (S4: the baseline), a
preset that was never compared with the baseline, two processes of one worker number, an unwritable preset."""

from __future__ import annotations

import time

import optuna
import pytest

from fipwc_cli.tune import storage
from tests.test_tune import tune  # noqa: F401 - the in-process `fipwc tune` fixture

FAST = ["sim.duration=0.3", "--runs", "6"]


def _study(tmp_path):
    return optuna.load_study(study_name="pd", storage=f"sqlite:///{tmp_path}/outputs/tune/pd.db")


def _kill_the_baseline_mid_trial(tmp_path, monkeypatch, tune):  # noqa: F811
    """Run `fipwc tune pd` whose first trial (the baseline) 'dies' with its process: RUNNING, heartbeat stale."""
    from fipwc_cli.tune import objective

    class Killed(BaseException):
        pass

    def dying(self, trial):
        storage_ = trial.study._storage
        storage_.record_heartbeat(trial._trial_id)
        raise Killed

    with monkeypatch.context() as mp:
        mp.setattr(objective.ControllerObjective, "__call__", dying)
        # Optuna fails a trial on KeyboardInterrupt or Exception, not on a kill: Killed leaves it RUNNING
        with pytest.raises(Killed):
            tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    (t0,) = _study(tmp_path).trials
    assert t0.state == optuna.trial.TrialState.RUNNING and t0.user_attrs.get("baseline")
    return t0


def test_s4_a_killed_baseline_is_failed_requeued_and_scored_before_a_preset(tmp_path, monkeypatch, tune):  # noqa: F811
    monkeypatch.setattr(storage, "GRACE_S", 1)
    monkeypatch.setattr(storage, "HEARTBEAT_S", 1)
    t0 = _kill_the_baseline_mid_trial(tmp_path, monkeypatch, tune)
    time.sleep(1.5)
    code, out, err = tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = _study(tmp_path).trials
    assert ts[0].state == optuna.trial.TrialState.FAIL  # the stale one, failed
    retried = [t for t in ts if t.system_attrs.get("failed_trial") == t0.number]
    assert len(retried) == 1 and retried[0].state == optuna.trial.TrialState.COMPLETE
    assert retried[0].user_attrs.get("baseline") and retried[0].params == retried[0].system_attrs["fixed_params"]
    assert "Preset written" in out and ("beats the baseline" in out or "The best trial is the baseline" in out)


def test_a_baseline_killed_before_its_first_heartbeat_is_failed_requeued_and_scored(tmp_path, monkeypatch,
                                                                                     tune):  # noqa: F811
    """A process killed between the trial's start and its first beat leaves a RUNNING trial with no heartbeat row,
    which Optuna's stale check skips: every rerun said "the baseline is re-queued first" and never did."""
    from fipwc_cli.tune import objective

    class Killed(BaseException):
        pass

    def dying(self, trial):
        raise Killed  # before any heartbeat: Optuna starts its heartbeat thread only inside optimize's trial

    monkeypatch.setattr(storage, "GRACE_S", 1)
    with monkeypatch.context() as mp:
        mp.setattr(optuna.storages.RDBStorage, "record_heartbeat", lambda self, trial_id: None)
        mp.setattr(objective.ControllerObjective, "__call__", dying)
        with pytest.raises(Killed):
            tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    (t0,) = _study(tmp_path).trials
    assert t0.state == optuna.trial.TrialState.RUNNING and t0.user_attrs.get("baseline")
    time.sleep(1.5)
    code, out, err = tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = _study(tmp_path).trials
    assert ts[0].state == optuna.trial.TrialState.FAIL
    retried = [t for t in ts if t.user_attrs.get("baseline") and t.state == optuna.trial.TrialState.COMPLETE]
    assert len(retried) == 1 and "Preset written" in out, out


def test_no_preset_is_written_before_the_baseline_is_scored(tmp_path, monkeypatch, tune):  # noqa: F811
    monkeypatch.setattr(storage, "GRACE_S", 3600)  # the killed trial is not stale yet: it may still be running
    _kill_the_baseline_mid_trial(tmp_path, monkeypatch, tune)
    code, out, err = tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    assert "No preset written: the baseline trial (the configured values) is not complete (running)" in out
    assert not (tmp_path / "conf" / "controller" / "pd_retuned.yaml").exists()


def test_two_processes_of_one_worker_number_draw_different_points(tmp_path):
    from fipwc_cli.tune.optuna_study import make_sampler
    from fipwc_cli.validate import compose

    cfg = compose(["+tune=pd", "tune.sampler=random"])
    study = optuna.create_study(storage=f"sqlite:///{tmp_path}/s.db", study_name="s")
    # both start on an empty study with tune.worker=0, so both were seeded (seed, 0, 0) before
    a, b = make_sampler(cfg, 0, 0), make_sampler(cfg, 0, 0)
    dist = {"x": optuna.distributions.FloatDistribution(0, 1)}
    study.sampler = a
    ta = study.ask(dist)
    study.sampler = b
    tb = study.ask(dist)
    assert ta.params != tb.params
    again = optuna.create_study(storage=f"sqlite:///{tmp_path}/t.db", study_name="t")
    again.sampler = make_sampler(cfg, 0, 0)
    assert again.ask(dist).params == ta.params  # still reproducible by (seed, worker, trial number)


def test_an_unwritable_preset_is_refused_before_the_first_trial(tmp_path, tune):  # noqa: F811
    (tmp_path / "conf").mkdir()
    (tmp_path / "conf" / "controller").write_text("a file where the preset folder should be")
    code, _, err = tune("pd", "--trials", "2", *FAST, f"tune.preset_dir={tmp_path}/conf")
    assert code == 2 and "pd_retuned.yaml could not be written after the trials" in err, err
    assert "tune.preset_dir=DIR" in err and "--out" not in err
    assert not (tmp_path / "outputs" / "tune" / "pd.db").exists() and len(err.strip().splitlines()) == 1


def _take_waiting_trials(url: str, barrier, out) -> None:
    """A spawned process: open the storage as ``fipwc tune`` does and take waiting trials until none is left."""
    from fipwc_cli.tune.storage import open_storage

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = optuna.load_study(study_name="s", storage=open_storage(url))
    barrier.wait()  # all start taking at once, as two tuning workers spawned together do
    got = []
    while (tid := study._pop_waiting_trial_id()) is not None:
        got.append(tid)
    out.put(got)


def test_processes_sharing_a_sqlite_study_never_take_the_same_waiting_trial(tmp_path):
    """Each enqueued trial (the baseline, a re-queued stale trial) goes to exactly one process. Before the
    storage began its SQLite transactions IMMEDIATE, four processes took 73 of 60 such trials (the same trial
    twice), and the second to finish one died with "Cannot tell a COMPLETE trial"."""
    import multiprocessing as mp

    url = f"sqlite:///{tmp_path}/s.db"
    study = optuna.create_study(study_name="s", storage=storage.open_storage(url))
    for i in range(60):
        study.enqueue_trial({"x": float(i)})
    ctx = mp.get_context("spawn")
    barrier, out = ctx.Barrier(4), ctx.Queue()
    procs = [ctx.Process(target=_take_waiting_trials, args=(url, barrier, out)) for _ in range(4)]
    for p in procs:
        p.start()
    taken = [t for _ in procs for t in out.get(timeout=120)]
    for p in procs:
        p.join(60)
    assert sorted(taken) == sorted(t._trial_id for t in study.get_trials()), "a trial taken twice, or not at all"
    assert all(t.state == optuna.trial.TrialState.RUNNING for t in study.get_trials())
