"""Real multiruns through Hydra's joblib and submitit_local launchers, checking each job's output."""

import pandas as pd
import pytest

FAST = ["--runs", "5", "sim.duration=0.2", "--no-progress"]


def _studies(cwd):
    return sorted((cwd / "outputs" / "studies").iterdir())


def test_mc_multirun_through_joblib(cli):
    r = cli("mc", "-m", "controller=pd,lqr", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *FAST)
    assert r.returncode == 0, r.stderr
    studies = _studies(cli.cwd)
    assert [s.name.split("-")[0] for s in studies] == ["lqr", "pd"]
    for s in studies:
        df = pd.read_parquet(s / "results.parquet")
        assert len(df) == 5 and df["controller"].iloc[0] == s.name.split("-")[0]
    jobs = sorted((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*/*_controller=*"))
    assert len(jobs) == 2
    for j in jobs:
        assert (j / ".hydra" / "config.yaml").exists()
        assert (j / "study_dir.txt").read_text().strip().endswith(tuple(s.name for s in studies))
    # the jobs really ran through joblib, two at a time
    assert "Joblib.Parallel(n_jobs=2" in r.stdout + r.stderr


def test_mc_multirun_through_submitit_local(cli, in_process):
    import os

    import yaml

    r = cli("mc", "-m", "controller=zero,pd", "hydra/launcher=submitit_local", *FAST)
    assert r.returncode == 0, r.stderr
    studies = _studies(cli.cwd)
    assert [s.name.split("-")[0] for s in studies] == ["pd", "zero"]
    assert all(len(pd.read_parquet(s / "results.parquet")) == 5 for s in studies)
    logs = list((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*/.submitit/*/*_log.out"))
    assert len(logs) == 2
    # each job records its share of the cores (as tests/cli/test_launcher_threads.py's slow test does on its own)
    want = max(1, (os.cpu_count() or 1) // 2)
    confs = sorted((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*/*/.hydra/hydra.yaml"))
    assert len(confs) == 2
    for f in confs:
        assert yaml.safe_load(f.read_text())["hydra"]["launcher"]["cpus_per_task"] == want
    # and a gathered table over the multirun folder, via the pointers the jobs left
    (sweep,) = list((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*"))
    code, _, err = in_process("compare", "--from", str(sweep), "mc.bootstrap=50")  # compare's rule: in-process
    assert code == 0, err
    (rep,) = list((cli.cwd / "outputs" / "compare").glob("*/*"))
    t = pd.read_csv(rep / "table1.csv")
    assert sorted(t["controller"]) == ["pd", "zero"]


# About 30 s (three processes importing torch): fipwc's launch path is one for every command, so the joblib sweep
# is proven in the default run by test_mc_multirun_through_joblib and training itself by tests/test_train.py.
@pytest.mark.slow
def test_train_multirun_through_joblib(cli):
    tiny = ["agent.total_timesteps=120", "agent.learning_starts=60", "agent.actor_layers=[8]",
            "agent.critic_layers=[8]", "agent.batch_size=16", "train.eval_freq=120", "train.eval_runs=2",
            "train.checkpoint_freq=120", "sim.duration=0.5", "train.tensorboard=false", "--no-progress"]
    r = cli("train", "-m", "seed=0,1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *tiny)
    assert r.returncode == 0, r.stderr
    for s in (0, 1):
        d = cli.cwd / "outputs" / "models" / f"ddpg-seed{s}"
        assert (d / "model.zip").stat().st_size > 0 and (d / "evaluations.csv").exists()
