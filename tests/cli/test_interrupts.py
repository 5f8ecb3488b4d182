"""Interruptions: SIGKILL and SIGINT mid-study, SIGINT mid-training, then --resume."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from tests.conftest import run_cli

STUDY = ["mc", "--runs", "60", "--chunk-size", "6", "sim.duration=4", "--no-progress"]


def _popen(args, cwd):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "fipwc_cli.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(pred, proc, timeout=120):
    t0 = time.time()
    while not pred():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout, "timed out"
        time.sleep(0.02)


def _parts(cwd):
    return sorted((cwd / "outputs" / "studies").glob("*/_parts/part-*.parquet.part"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted study, computed once for the module's two mc tests (one fipwc process fewer)."""
    cwd = tmp_path_factory.mktemp("ref")
    r = run_cli([*STUDY, "mc.studies_dir=ref"], cwd)
    assert r.returncode == 0, r.stderr
    (d,) = list((cwd / "ref").iterdir())
    return pd.read_parquet(d / "results.parquet")


def test_sigkill_then_resume_is_bit_identical(cli, reference):
    p = _popen(STUDY, cli.cwd)
    _wait_for(lambda: len(_parts(cli.cwd)) >= 2, p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    (d,) = list((cli.cwd / "outputs" / "studies").iterdir())
    assert not (d / "results.parquet").exists()  # nothing claims to be complete
    n_before = len(_parts(cli.cwd))
    assert 2 <= n_before < 10
    for f in _parts(cli.cwd):  # every part under its final name is whole
        assert len(pd.read_parquet(f)) == 6
    r = cli(*STUDY, "--resume")
    assert r.returncode == 0, r.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(d / "results.parquet"), reference, check_exact=True)
    assert not list(d.rglob("*.tmp-*"))


def test_sigint_stops_after_the_chunk_and_prints_the_resume_command(cli, reference):
    p = _popen(STUDY, cli.cwd)
    _wait_for(lambda: len(_parts(cli.cwd)) >= 1, p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode != 0
    assert "stopped with" in err and "--resume" in err, err
    assert "Traceback" not in err
    (d,) = list((cli.cwd / "outputs" / "studies").iterdir())
    assert not (d / "results.parquet").exists()
    assert 1 <= len(_parts(cli.cwd)) < 10
    r = cli(*STUDY, "--resume")
    assert r.returncode == 0, r.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(d / "results.parquet"), reference, check_exact=True)


TRAIN_STEPS = 2000


def test_sigint_in_training_saves_a_checkpoint_and_resume_continues(cli):
    # SIGINT comes about 100 steps in (the monitor's first lines); the resume runs the rest, so the total is kept
    # small (2,000 steps: a few seconds) but far above where the signal lands.
    args = ["train", f"agent.total_timesteps={TRAIN_STEPS}", "agent.learning_starts=100", "agent.actor_layers=[8]",
            "agent.critic_layers=[8]", "agent.batch_size=16", "agent.gradient_steps=1", "agent.actor_warmup=0",
            "train.n_envs=4", "train.eval_freq=100000", "train.eval_runs=2", "train.checkpoint_freq=100000",
            "sim.duration=0.5", "train.tensorboard=false", "--no-progress"]
    p = _popen(args, cli.cwd)
    run = cli.cwd / "outputs" / "models" / "ddpg-seed0"
    monitor = run / "monitor-0.csv"  # the batched env's episode log
    _wait_for(lambda: monitor.exists() and len(monitor.read_text().splitlines()) > 6, p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode != 0
    assert "checkpoint saved" in err and "--resume" in err, err
    ckpts = list((run / "checkpoints").glob("ckpt_*"))  # one folder: model and replay buffer
    assert len(ckpts) == 1 and not (run / "model.zip").exists()
    steps = int(ckpts[0].name.split("_")[1])
    assert 0 < steps < TRAIN_STEPS
    r = cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    import json

    info = json.loads((run / "train_info.json").read_text())
    assert info["resumed_from"] == steps and (run / "model.zip").exists()
