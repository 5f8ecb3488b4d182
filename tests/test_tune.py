"""`fipwc tune`: Optuna studies stored in SQLite, continued by a rerun, shared by workers,
pruned on validation reports, stopped cleanly by Ctrl-C; bad input refused before anything is written."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import optuna
import pytest
import yaml

FAST = ["sim.duration=0.5"]  # 50-step episodes: the tuning mechanics, not the control problem


def trials(db, name: str) -> list:
    return optuna.load_study(study_name=name, storage=f"sqlite:///{db}").trials


@pytest.fixture
def tune(in_process):
    """``tune(*args)`` runs ``fipwc tune ARGS`` in this process (``tests/conftest.in_process``)."""
    return lambda *args: in_process("tune", *args)


def test_pd_twice_on_one_sqlite_file_continues_the_study(tmp_path, tune):
    args = ["pd", "--trials", "4", "--runs", "20", *FAST, f"tune.preset_dir={tmp_path}/conf"]
    code, out, err = tune(*args)
    assert code == 0, err
    assert "0 trials so far" in out and "Top 4 of 4 complete trials" in out
    code, out, err = tune(*args)
    assert code == 0, err
    assert "4 trials so far" in out
    ts = trials(tmp_path / "outputs" / "tune" / "pd.db", "pd")
    assert [t.number for t in ts] == list(range(8))
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in ts)
    assert len({tuple(sorted(t.params.items())) for t in ts}) == 8  # the rerun does not repeat the first's points
    # Trial 0 is the configured PD (the baseline), and the preset is a controller config fipwc can select.
    pd = yaml.safe_load((tmp_path / "conf" / "controller" / "pd_retuned.yaml").read_text())
    assert ts[0].params["kp_phi"] == pytest.approx(-1.013)
    assert pd["name"] == "pd" and pd["label"] == "pd_retuned" and set(pd["gains"]) == set(ts[0].params)
    best = max((t for t in ts), key=lambda t: t.value)
    assert pd["gains"] == pytest.approx(best.params)
    for png in ("history", "importances", "slice"):
        assert (tmp_path / "outputs" / "tune" / "pd" / f"{png}.png").stat().st_size > 1000
    assert "Best trial" in out and "select it with controller=pd_retuned" in out


def test_a_changed_setting_is_refused_instead_of_mixed_into_the_study(tmp_path, tune):
    base = ["pd", "--trials", "1", "--runs", "5", *FAST, f"tune.preset_dir={tmp_path}/conf"]
    assert tune(*base)[0] == 0
    code, _, err = tune(*base, "disturbance=no_zdot")
    assert code == 2 and "was tuned with a different disturbance" in err and "tune.name=NEW" in err
    assert len(trials(tmp_path / "outputs" / "tune" / "pd.db", "pd")) == 1


def test_a_study_tuned_by_other_code_is_refused_instead_of_mixed_into(tmp_path, tune, monkeypatch):
    from fipwc_cli.tune import optuna_study

    base = ["pd", "--trials", "1", "--runs", "5", *FAST, f"tune.preset_dir={tmp_path}/conf"]
    assert tune(*base)[0] == 0
    monkeypatch.setattr(optuna_study, "code_version", lambda: "0" * 64)  # an upgraded fipwc continuing it
    code, _, err = tune(*base)
    assert code == 2 and "was tuned with a different code" in err and "tune.name=NEW" in err
    assert len(trials(tmp_path / "outputs" / "tune" / "pd.db", "pd")) == 1


def test_nelder_mead_option_starts_from_the_configured_gains(tmp_path, tune):
    code, _, err = tune("pd", "--trials", "5", "--runs", "10", *FAST, "tune.sampler=nelder_mead",
                        f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = trials(tmp_path / "outputs" / "tune" / "pd.db", "pd")
    assert len(ts) == 5 and ts[0].params["kd_z"] == pytest.approx(-0.6124)


def test_two_worker_processes_share_the_study(tmp_path, tune):
    # the parent in this process (the two workers are real spawned processes either way)
    code, _, err = tune("pd", "--trials", "4", "--runs", "10", *FAST, "--n-jobs", "2",
                        f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = trials(tmp_path / "outputs" / "tune" / "pd.db", "pd")
    assert sorted(t.number for t in ts) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in ts)


ES_TINY = ["sim.duration=0.2", "agent.es.generations=2", "agent.es.eval_every=1", "agent.es.pairs=2",
           "agent.es.runs=3", "train.eval_runs=3", "tune.space.pairs.high=3", "tune.space.pairs.low=2"]


def test_es_target_reports_validation_means_and_prunes(tmp_path, tune):
    code, out, err = tune("es", "--trials", "2", "--runs", "4", *ES_TINY, "tune.pruner=threshold",
                          "tune.pruner_threshold=0", f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = trials(tmp_path / "outputs" / "tune" / "es.db", "es")
    # Every validation mean is negative, so a floor of 0 prunes each trial at its first report.
    assert [t.state for t in ts] == [optuna.trial.TrialState.PRUNED] * 2
    assert all(list(t.intermediate_values) == [1] for t in ts)
    assert "No complete trial" in out
    assert not (tmp_path / "conf").exists()  # no preset from pruned trials


def test_es_target_with_median_pruner_writes_an_agent_preset(tmp_path, tune):
    code, _, err = tune("es", "--trials", "3", "--runs", "4", *ES_TINY, "tune.pruner_startup_trials=1",
                        f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = trials(tmp_path / "outputs" / "tune" / "es.db", "es")
    assert {t.state for t in ts} <= {optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED}
    assert all(t.intermediate_values for t in ts)
    agent = yaml.safe_load((tmp_path / "conf" / "agent" / "es_tuned.yaml").read_text())
    best = max((t for t in ts if t.state == optuna.trial.TrialState.COMPLETE), key=lambda t: t.value)
    assert agent["name"] == "es_tuned" and agent["es"]["sigma"] == pytest.approx(best.params["sigma"])
    assert agent["es"]["generations"] == 80  # the preset's own training length, not the tuning budget
    ctrl = yaml.safe_load((tmp_path / "conf" / "controller" / "es_tuned.yaml").read_text())
    assert ctrl["name"] == "policy" and os.path.isfile(ctrl["path"])
    assert (tmp_path / "outputs" / "tune" / "es" / "intermediate.png").is_file()


def test_ctrl_c_finishes_the_running_trial_and_leaves_the_study_consistent(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    p = subprocess.Popen([sys.executable, "-m", "fipwc_cli.cli", "tune", "pd", "--trials", "500", "--runs", "50",
                          *FAST, f"tune.preset_dir={tmp_path}/conf"], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    db = tmp_path / "outputs" / "tune" / "pd.db"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        time.sleep(0.5)
        try:
            if sum(t.state == optuna.trial.TrialState.COMPLETE for t in trials(db, "pd")) >= 2:
                break
        except Exception:  # the study does not exist yet
            continue
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert "finishing the running trial" in err
    ts = trials(db, "pd")
    assert 2 <= len(ts) < 500
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in ts)  # none left RUNNING
    assert "Best trial" in out


FILE = "a_regular_file"
BAD = [
    (["tune", "bogus"], "unknown tune target 'bogus'; choose one of ddpg, es, nonlinear, pd"),
    (["tune", "pd", "tune.storage=not a url"], "tune.storage='not a url' is not a database URL"),
    (["tune", "pd", "--storage", "nosuchdb://x/y"], "unknown database back-end 'nosuchdb'"),
    (["tune", "pd", "tune.storage=sqlite://"], "is an in-memory SQLite database"),
    (["tune", "pd", f"tune.storage=sqlite:///{FILE}/sub/pd.db"], "is not writable (cannot create"),
    (["tune", "pd", "tune.space.kp_phi.low=3", "tune.space.kp_phi.high=3"],
     "tune.space.kp_phi is an empty range [3, 3]; low must be below high"),
    (["tune", "pd", "tune.space.kd_z.low=5", "tune.space.kd_z.high=-5"],
     "tune.space.kd_z is an inverted range [5, -5]; low must be below high (e.g. tune.space.kd_z.low=-5"),
    (["tune", "es", "tune.space.lr.low=0"], "tune.space.lr samples log-uniformly, so low must be positive"),
    (["tune", "pd", "--seed", "0"], "tune.seed=0 is the evaluation seed of fipwc mc and compare"),
    (["tune", "es", "--seed", "10000"], "tune.seed=10000 is training's validation seed (train.eval_seed)"),
    (["tune", "pd", "--trials", "0"], "trials must be a positive integer, got 0"),
    (["tune", "pd", "tune.sampler=grid"], "tune.sampler must be one of tpe, random, nelder_mead"),
    (["tune", "pd", "tune.preset=pd"], "tune.preset='pd' would replace a shipped preset"),
    (["tune", "nonlinear", "tune.objective=paper"], "tune.objective must be mean for target 'nonlinear'"),
]


@pytest.mark.parametrize("args,msg", BAD, ids=[" ".join(a[1:]) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, tune, args, msg):
    (tmp_path / FILE).write_text("")
    code, _, err = tune(*args[1:])  # refused before Hydra runs
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), err
    assert msg in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [FILE]  # no outputs/, no database, no preset


@pytest.mark.slow
def test_ddpg_target_trains_in_resumed_segments_and_keeps_the_preset_length(tmp_path, tune):
    code, _, err = tune("ddpg", "--trials", "2", "--runs", "4", "sim.duration=0.2", "agent.total_timesteps=2048",
                        "agent.buffer_size=2048", "train.eval_freq=1024", "agent.learning_starts=256",
                        "agent.actor_warmup=0", "train.eval_runs=3", "tune.pruner_startup_trials=1",
                        f"tune.preset_dir={tmp_path}/conf")
    assert code == 0, err
    ts = trials(tmp_path / "outputs" / "tune" / "ddpg.db", "ddpg")
    assert list(ts[0].intermediate_values) == [1024, 2048]  # two segments, the second resumed
    assert not (tmp_path / "outputs" / "tune" / "ddpg" / "trials" / "0000" / "ddpg-seed0" / "checkpoints").exists()
    agent = yaml.safe_load((tmp_path / "conf" / "agent" / "ddpg_tuned.yaml").read_text())
    assert agent["total_timesteps"] == 4_000_000 and agent["buffer_size"] == 1_000_000


def test_processes_opening_a_new_storage_at_once_all_get_it(tmp_path):
    """Both create the schema; without the retry in open_storage the loser failed on the schema version's
    UNIQUE constraint (10 of 18 processes did, six at a time) — the cause of a flaky Ctrl-C test in CI."""
    code = f"from fipwc_cli.tune.storage import open_storage; open_storage('sqlite:///{tmp_path}/s.db')"
    ps = [subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True) for _ in range(4)]
    errs = [p.communicate(timeout=120)[1] for p in ps]
    assert [p.returncode for p in ps] == [0, 0, 0, 0], errs
