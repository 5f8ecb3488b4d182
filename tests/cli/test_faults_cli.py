"""Fault injection through real processes (docs/reliability.md): a SIGKILLed parent's workers, SIGTERM and an
ignored SIGINT in training, option contradictions. Kept small: tiny studies and a few hundred training steps.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import scaled

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _popen(args, cwd, **kw):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "fipwc_cli.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _children(pid: int) -> set[int]:
    out = set()
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(p.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(pred, proc, timeout):
    t0 = time.time()
    while not pred():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout, "timed out"
        time.sleep(0.05)


def test_workers_die_with_a_sigkilled_parent(tmp_path):
    args = ["mc", "--runs", "400", "--chunk-size", "50", "--workers", "2", "sim.duration=4", "--no-progress",
            "threads=1"]
    p = _popen(args, tmp_path)
    # the two spawned workers (and the resource tracker) are its children
    _wait_for(lambda: len(_children(p.pid)) >= 2, p, scaled(120))
    time.sleep(0.5)
    kids = _children(p.pid)
    p.kill()
    p.wait()
    t0 = time.time()
    while any(_alive(k) for k in kids) and time.time() - t0 < scaled(20):
        time.sleep(0.1)
    left = [k for k in kids if _alive(k)]
    for k in left:  # do not leave them behind if the test fails
        os.kill(k, signal.SIGKILL)
    assert not left, f"orphans left running: {left}"


TRAIN = ["train", "agent.total_timesteps=40000", "agent.learning_starts=100", "agent.actor_layers=[8]",
         "agent.critic_layers=[8]", "agent.batch_size=16", "agent.gradient_steps=1", "agent.actor_warmup=0",
         "train.n_envs=4", "train.eval_freq=100000", "train.eval_runs=2", "train.checkpoint_freq=100000",
         "agent.buffer_size=5000", "sim.duration=0.5", "train.tensorboard=false", "--no-progress", "threads=1"]


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as nohup, `cmd &` in a script, and some CI runners start it


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT under nohup"])
def test_training_stops_on_sigterm_and_on_an_inherited_ignored_sigint_with_a_checkpoint(tmp_path, sig):
    p = _popen(TRAIN, tmp_path, preexec_fn=_ignore_sigint if "nohup" in sig else None)
    monitor = tmp_path / "outputs" / "models" / "ddpg-seed0" / "monitor-0.csv"
    _wait_for(lambda: monitor.exists() and len(monitor.read_text().splitlines()) > 6, p, scaled(120))
    p.send_signal(signal.SIGTERM if sig == "SIGTERM" else signal.SIGINT)
    _, err = p.communicate(timeout=scaled(120))
    assert p.returncode == 2, err
    name = sig.split()[0]
    assert f"training stopped by {name} at" in err and "checkpoint saved" in err and "Traceback" not in err, err
    ckpts = list((monitor.parent / "checkpoints").glob("ckpt_*"))
    assert len(ckpts) == 1 and (ckpts[0] / "model.zip").is_file() and (ckpts[0] / "replay_buffer.pkl").is_file()


ES = ["train", "agent=es", "agent.es.generations=400", "agent.es.pairs=2", "agent.es.runs=40",
      "agent.es.eval_every=3", "train.eval_runs=3", "sim.duration=1", "--no-progress", "threads=1"]


def test_es_ctrl_c_saves_a_checkpoint_and_never_crashes(tmp_path):
    """3 of 10 Ctrl-Cs of ES segfaulted in draw_runs (a KeyboardInterrupt raised while numba unboxed a generator);
    the handler now only sets a flag. Signals at two moments: early (while the first generations run) and later."""
    for k, delay in enumerate((0.0, 0.7)):
        cwd = tmp_path / str(k)
        cwd.mkdir()
        p = _popen(ES, cwd)
        log = cwd / "outputs" / "models" / "es-seed0" / "es_log.csv"
        _wait_for(lambda log=log: log.exists() and len(log.read_text().splitlines()) >= 2, p, scaled(120))
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=scaled(120))
        assert p.returncode == 2, (p.returncode, err)
        assert "training stopped by SIGINT after generation" in err and "Traceback" not in err, err
        assert err.strip().splitlines()[-1].startswith("Stopped: ") and "Error:" not in err, err  # not an error
        assert list((log.parent / "checkpoints").glob("ckpt_*"))


CONTRADICTIONS = [
    (["train", "--resume", "--overwrite"], "--resume continues a run and --overwrite replaces it: pass one of them"),
    (["mc", "--resume", "--rerun"], "--resume continues a stored study and --rerun recomputes it from scratch"),
    (["mc", "--controller", "pd", "controller=lqr"], "--controller pd and the override controller=lqr contradict"),
    (["compare", "--from", "somewhere", "--runs", "100", "--controllers", "pd"],
     "--from somewhere re-renders the stored studies as they are, so --runs, --controllers would be ignored"),
    (["train", "agent=es", "--steps", "100"], "agent=es trains for agent.es.generations, not --steps"),
    # es_memory inherits algo: es through its defaults list; the old regex on the preset file missed it.
    (["train", "--agent", "es_memory", "--steps", "100"], "agent=es_memory trains for agent.es.generations"),
    (["mc", "-c", "ddpg", "threads=-2"], "threads must be null (auto), 0 (auto) or a positive integer, got -2"),
]


@pytest.mark.parametrize(("args", "msg"), CONTRADICTIONS)
def test_contradictory_or_ignored_options_are_refused_in_one_line(in_process, tmp_path, args, msg):
    """In this process (tests/conftest.in_process: the same entry point; an interpreter start costs 2-3 s a case);
    the console script itself on two of the cases below."""
    code, _, err = in_process(*args)
    assert code == 2 and msg in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "outputs").exists()


@pytest.mark.parametrize(("args", "msg"), [CONTRADICTIONS[0], CONTRADICTIONS[-1]])
def test_contradictory_options_through_the_console_script(tmp_path, args, msg):
    from tests.conftest import run_cli

    r = run_cli(args, tmp_path, timeout=120)
    assert r.returncode == 2 and msg in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "outputs").exists()
