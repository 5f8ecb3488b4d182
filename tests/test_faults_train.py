"""Fault injection on training (docs/reliability.md): kills while a checkpoint is written (in this process, and a
real process exit inside the checkpoint's temporary folder), resumes without a checkpoint or of a finished run,
duplicated logs, two trainers, ES's best model against its validation rows (S3), ES's episode count across a resume.
Tiny runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from fipwc_cli.errors import ConfigError, Interrupted, UserError
from fipwc_cli.train import checkpoints, es
from fipwc_cli.train.run import check_run_folder, load_info, run_dir, train
from fipwc_cli.validate import compose
from tests.conftest import REPO, scaled

TINY = ["agent.total_timesteps=320", "agent.learning_starts=100", "agent.actor_layers=[8]",
        "agent.critic_layers=[8]", "agent.batch_size=32", "train.eval_freq=160", "train.eval_runs=4",
        "train.checkpoint_freq=160", "sim.duration=1.0", "train.progress=false", "train.tensorboard=false",
        "train.n_envs=4", "agent.buffer_size=2000"]
TINY_ES = ["agent=es", "agent.es.generations=4", "agent.es.pairs=2", "agent.es.runs=3", "agent.es.eval_every=1",
           "train.eval_runs=3", "sim.duration=0.5", "train.progress=false", "agent.actor_layers=[4]"]
TINY_MEMORY = ["agent=es_memory", "agent.es.generations=2", "agent.es.pairs=2", "agent.es.runs=3",
               "agent.es.eval_every=1", "train.eval_runs=3", "sim.duration=0.3", "train.progress=false",
               "agent.actor_layers=[4]"]  # tests/test_memory_policy.py's TINY: the relative fitness on a base law


class Killed(BaseException):
    pass


def cfg(tmp_path, *extra, base=TINY):
    return compose([*base, f"train.out_dir={tmp_path}", *extra])


def _ckpts(d):
    return [n for _, n in checkpoints.all_checkpoints(d)]


def test_a_kill_while_a_checkpoint_is_written_leaves_the_last_complete_one(tmp_path, monkeypatch):
    from stable_baselines3 import DDPG

    real = DDPG.save_replay_buffer
    calls = {"n": 0}

    def dying(self, path):
        calls["n"] += 1
        if calls["n"] == 2:  # the second checkpoint: its model is written, its buffer half-way
            with open(path, "wb") as f:
                f.write(b"\x80\x04half a pickle")
            raise Killed
        return real(self, path)

    with monkeypatch.context() as mp:
        mp.setattr(DDPG, "save_replay_buffer", dying)
        with pytest.raises(Killed):
            train(cfg(tmp_path, "agent.total_timesteps=480"))
    d = run_dir(cfg(tmp_path))
    assert _ckpts(d) == [160]  # the half-written one is not under a checkpoint name
    ev = pd.read_csv(d / "evaluations.csv")
    assert ev["timesteps"].tolist() == [160, 320]  # the killed run had evaluated 320 already
    train(cfg(tmp_path, "train.resume=true", "agent.total_timesteps=480"))
    assert load_info(d)["resumed_from"] == 160 and _ckpts(d) == [320, 480]
    # the log rows from after the checkpoint were dropped before the resumed run wrote its own: no duplicates
    assert pd.read_csv(d / "evaluations.csv")["timesteps"].tolist() == [160, 320, 480]
    steps = pd.read_csv(d / "progress.csv")["time/total_timesteps"]
    assert steps.is_monotonic_increasing and steps.is_unique
    assert not list((d / "checkpoints").glob(".*"))


DIE_IN_CHECKPOINT = """
import os, sys
from stable_baselines3 import DDPG
from fipwc_cli.train.run import train
from fipwc_cli.validate import compose

real, calls = DDPG.save_replay_buffer, []

def dying(self, path):  # the second checkpoint: its model written, its buffer half-way, then the process is gone
    calls.append(path)
    if len(calls) == 2:
        with open(path, "wb") as f:
            f.write(b"\\x80\\x04half a pickle")
            f.flush()
        os._exit(9)  # no exception, no cleanup: as a kill
    return real(self, path)

DDPG.save_replay_buffer = dying
train(compose(sys.argv[1:]))
"""


def test_a_process_killed_inside_a_checkpoints_temporary_folder_resumes_consistently(tmp_path):
    """A real process end (os._exit, no cleanup) while the checkpoint's temporary folder is written leaves that
    hidden folder behind and the last complete checkpoint under its name; --resume drops the folder, puts the
    checkpoint's logs back and completes a run whose logs, checkpoints, best model and totals agree."""
    short = ["agent.total_timesteps=240", "train.checkpoint_freq=80", "train.eval_freq=80"]
    args = [*TINY, f"train.out_dir={tmp_path}", *short]
    p = subprocess.run([sys.executable, "-c", DIE_IN_CHECKPOINT, *args], cwd=REPO, capture_output=True, text=True,
                       timeout=scaled(300))
    assert p.returncode == 9, p.stderr[-2000:]
    d = run_dir(cfg(tmp_path))
    half = list((d / "checkpoints").glob(".ckpt_160.tmp-*"))
    assert len(half) == 1 and (half[0] / "model.zip").is_file()
    assert (half[0] / "replay_buffer.pkl").read_bytes().endswith(b"half a pickle")
    assert _ckpts(d) == [80] and not (d / "train_info.json").exists()
    assert pd.read_csv(d / "evaluations.csv")["timesteps"].tolist() == [80, 160]  # evaluated 160 before dying
    wall_80 = checkpoints.read_state(d / "checkpoints" / "ckpt_80")["wall_seconds"]
    train(cfg(tmp_path, "train.resume=true", *short))
    assert not list((d / "checkpoints").glob(".*")) and _ckpts(d) == [160, 240]
    ev = pd.read_csv(d / "evaluations.csv")
    assert ev["timesteps"].tolist() == [80, 160, 240]  # the dead session's 160 row was dropped, then redone
    steps = pd.read_csv(d / "progress.csv")["time/total_timesteps"]
    assert steps.is_monotonic_increasing and steps.is_unique and steps.max() == 240
    info = load_info(d)
    assert info["resumed_from"] == 80 and info["total_timesteps"] == 240
    # the whole run's wall time: the sessions up to the checkpoint resumed from, and the resumed one
    assert info["wall_seconds"] == pytest.approx(wall_80 + info["wall_seconds_this_session"], abs=0.02)
    assert _members(d / "model.zip") == _members(d / "checkpoints" / "ckpt_240" / "model.zip")
    state = checkpoints.read_state(d / "checkpoints" / "ckpt_240")
    assert state["best"] == pytest.approx(ev["mean"].max(), abs=1e-6)
    assert state["best_step"] == int(ev["timesteps"][ev["mean"].idxmax()])
    from stable_baselines3 import DDPG

    DDPG.load(d / "checkpoints" / "ckpt_240" / "model.zip").load_replay_buffer(
        d / "checkpoints" / "ckpt_240" / "replay_buffer.pkl")  # the resumed run's buffer is whole


def test_resume_refusals_and_extending_a_finished_run(tmp_path):
    d = run_dir(cfg(tmp_path))
    d.mkdir(parents=True)
    (d / "config.yaml").write_text("killed before its first checkpoint\n")
    with pytest.raises(ConfigError, match="has no complete checkpoint; drop --resume and pass --overwrite"):
        check_run_folder(cfg(tmp_path, "train.resume=true"))
    with pytest.raises(ConfigError, match=r"--resume continues run .* and --overwrite replaces it"):
        check_run_folder(cfg(tmp_path, "train.resume=true", "train.overwrite=true"))
    train(cfg(tmp_path, "agent.total_timesteps=160", "train.overwrite=true", "train.keep_checkpoints=1"))
    with pytest.raises(ConfigError, match=r"has finished 160 decisions and the target is 160: pass a larger"):
        check_run_folder(cfg(tmp_path, "agent.total_timesteps=160", "train.resume=true"))
    model = (d / "model.zip").read_bytes()
    train(cfg(tmp_path, "train.resume=true", "train.keep_checkpoints=1"))  # 320 > 160: extends it
    assert load_info(d)["resumed_from"] == 160 and (d / "model.zip").read_bytes() != model
    assert _ckpts(d) == [320]  # keep_checkpoints=1
    assert pd.read_csv(d / "evaluations.csv")["timesteps"].tolist() == [160, 320]


HOLD = """
import sys, time
from pathlib import Path
from fipwc_cli.results import lock
with lock.exclusive(Path(sys.argv[1]), "Training run"):
    print("held", flush=True)
    time.sleep(30)
"""


def test_a_second_trainer_of_the_same_run_is_refused_naming_the_first(tmp_path):
    d = run_dir(cfg(tmp_path))
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(UserError, match=rf"is being written by process {p.pid}"):
            train(cfg(tmp_path, "train.overwrite=true"))
    finally:
        p.kill()
        p.wait()


def _members(path) -> dict[str, bytes]:
    import zipfile

    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def _best_consistent(d):
    """best_model.zip scores the best mean of evaluations.csv (the validation row names the model kept)."""
    from fipwc_cli.builders import scenario_from_cfg
    from fipwc_cli.train.evaluation import score
    from tests.helpers import load_policy

    c = compose([*TINY_ES])
    sc = scenario_from_cfg(c)
    reward, _, _ = score(load_policy(str(d / "best_model.zip"), sc.sim, sc.reward), c, sc)
    ev = pd.read_csv(d / "evaluations.csv")
    return round(float(reward.mean()), 6) == pytest.approx(ev["mean"].max(), abs=2e-6), ev


@pytest.mark.parametrize("moment", ["in the checkpoint", "publishing"])
def test_s3_es_best_model_and_its_validation_row_are_one_state(tmp_path, monkeypatch, moment):
    full = train(cfg(tmp_path / "full", base=TINY_ES))
    real_save, real_publish = checkpoints.save, checkpoints.publish
    count = {"save": 0}

    def save(d, steps, write_state, meta, keep, amend=None):
        count["save"] += 1
        if count["save"] == 3 and moment == "in the checkpoint":
            def dying(snap):
                amend(snap)
                raise Killed
            return real_save(d, steps, write_state, meta, keep, dying)
        return real_save(d, steps, write_state, meta, keep, amend)

    def publish(src, dest):
        if count["save"] == 3 and dest.name == "evaluations.csv":
            raise Killed  # the model and best model are in the run folder, the row naming them is not
        return real_publish(src, dest)

    with monkeypatch.context() as mp:
        mp.setattr(checkpoints, "save", save)
        if moment == "publishing":
            mp.setattr(checkpoints, "publish", publish)
        with pytest.raises(Killed):
            train(cfg(tmp_path / "part", base=TINY_ES))
    d = train(cfg(tmp_path / "part", "train.resume=true", base=TINY_ES))
    assert (full / "theta.json").read_text() == (d / "theta.json").read_text()
    ok, ev = _best_consistent(d)
    assert ok and ev["timesteps"].tolist() == [1, 2, 3, 4]
    assert pd.read_csv(full / "evaluations.csv").equals(ev)
    assert _members(full / "best_model.zip")["policy.pth"] == _members(d / "best_model.zip")["policy.pth"]
    state = json.loads((d / "checkpoints" / "ckpt_4" / "state.json").read_text())
    assert state["best"] == pytest.approx(ev["mean"].max(), abs=1e-6)
    assert np.argmax(ev["mean"].to_numpy()) + 1 == state["best_step"]


@pytest.mark.parametrize("how", ["SIGTERM", "kill"])
def test_es_episodes_after_a_resume_equal_an_uninterrupted_runs(tmp_path, monkeypatch, how):
    """train_info.json's episodes count the whole run: a session stopped by SIGTERM after its first generation, or
    killed after that generation's checkpoint, writes no train_info.json, and the resumed one counted only its own
    generations (it read the earlier sessions' totals from train_info.json). Checkpoints carry the totals now."""
    full = train(cfg(tmp_path / "full", base=TINY_MEMORY))
    with monkeypatch.context() as mp:
        if how == "SIGTERM":
            real = es.ESTraining.generation

            def generation(self, g):
                if g == 0:
                    os.kill(os.getpid(), signal.SIGTERM)  # the handler sets the stop flag: stop after this one
                return real(self, g)

            mp.setattr(es.ESTraining, "generation", generation)
            with pytest.raises(Interrupted, match="stopped by SIGTERM after generation 1 of 2"):
                train(cfg(tmp_path / "part", base=TINY_MEMORY))
        else:
            real_save = checkpoints.save

            def save(*args, **kw):
                real_save(*args, **kw)
                raise Killed  # right after the first checkpoint: nothing else of the session is written

            mp.setattr(checkpoints, "save", save)
            with pytest.raises(Killed):
                train(cfg(tmp_path / "part", base=TINY_MEMORY))
    d = run_dir(cfg(tmp_path / "part", base=TINY_MEMORY))
    assert _ckpts(d) == [1] and not (d / "train_info.json").exists()
    d = train(cfg(tmp_path / "part", "train.resume=true", base=TINY_MEMORY))
    info, ref = load_info(d), load_info(full)
    assert info["resumed_from"] == 1 and ref["resumed_from"] == 0
    assert info["episodes"] == ref["episodes"] == 2 * (2 * 2) * 3 * 2  # generations · 2·pairs · runs · scenarios
    assert (full / "theta.json").read_text() == (d / "theta.json").read_text()
    assert pd.read_csv(full / "evaluations.csv").equals(pd.read_csv(d / "evaluations.csv"))
