"""The lease (fipwc_cli/results/lease.py): the lock the shards of a study rely on where ``flock`` may not hold.

It relies on an atomic ``mkdir`` and ``rename`` and on heartbeats timed by the waiter's own clock. Tested:
exclusion between processes (with ``flock`` turned off, as on a file system that ignores it), a dead holder on this
host broken at once, a silent holder on another host broken after the stale time and a beating one never, several
breakers of one stale lease leaving exactly one holder, and a holder that lost its lease stopping before it writes.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from contextlib import nullcontext

import pytest

from fipwc_cli.errors import StudyError, UserError
from fipwc_cli.results import lease
from tests.conftest import REPO

HOLD = """
import sys, time
from pathlib import Path
from fipwc_cli.results import lease
held = lease.acquire(Path(sys.argv[1]), "test")
print("held", flush=True)
time.sleep(float(sys.argv[2]))
held.release()
"""


def _holder(path, seconds, env=None):
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(path), str(seconds)], cwd=REPO, stdout=subprocess.PIPE,
                         text=True, env=env)
    assert p.stdout.readline().strip() == "held"
    return p


def _fake_owner(path, host="elsewhere", pid=1, token="t0", beat=0):
    folder = path.parent / f"{path.name}{lease.SUFFIX}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / lease.OWNER).write_text(json.dumps({"host": host, "pid": pid, "token": token, "beat": beat}))
    return folder


def test_another_process_holding_it_excludes_and_is_named(tmp_path):
    p = _holder(tmp_path / "x", 30)
    try:
        with pytest.raises(UserError, match=rf"is being written by process {p.pid} on host .*; wait for it"):
            lease.acquire(tmp_path / "x", "Study s", wait=False)
    finally:
        p.kill()
        p.wait()


def test_a_live_holders_own_heartbeat_keeps_its_lease_past_the_stale_time(tmp_path, monkeypatch):
    import os

    monkeypatch.setenv("FIPWC_LEASE_STALE_S", "0.5")
    p = _holder(tmp_path / "x", 3.0, env=dict(os.environ))
    t0 = time.monotonic()
    held = lease.acquire(tmp_path / "x", "test")  # six stale times: only its release lets this one in
    assert time.monotonic() - t0 > 2.0 and p.wait(10) == 0
    held.release()


def test_a_killed_holder_on_this_host_is_broken_at_once(tmp_path):
    p = _holder(tmp_path / "x", 60)
    p.send_signal(signal.SIGKILL)
    p.wait()
    t0 = time.monotonic()
    held = lease.acquire(tmp_path / "x", "test", wait=False, stale_s=60)  # no waiting for the stale time
    assert time.monotonic() - t0 < 5 and held.still_mine()
    held.release()
    assert not (tmp_path / f"x{lease.SUFFIX}").exists()


def test_a_silent_holder_elsewhere_is_broken_after_the_stale_time_only(tmp_path):
    _fake_owner(tmp_path / "x")
    with pytest.raises(UserError, match="process 1 on host elsewhere"):
        lease.acquire(tmp_path / "x", "test", wait=False, stale_s=1.0)
    t0 = time.monotonic()
    held = lease.acquire(tmp_path / "x", "test", stale_s=1.0)
    assert time.monotonic() - t0 >= 1.0 and held.still_mine()
    held.release()


def test_a_beating_holder_elsewhere_is_never_broken(tmp_path):
    folder = _fake_owner(tmp_path / "x")
    stop = threading.Event()

    def beat():
        n = 0
        while not stop.wait(0.2):
            n += 1
            (folder / lease.OWNER).write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "t0", "beat": n}))

    t = threading.Thread(target=beat)
    t.start()
    got = {}

    def take():
        got["lease"] = lease.acquire(tmp_path / "x", "test", stale_s=1.0)
        got["at"] = time.monotonic()

    taker = threading.Thread(target=take)
    taker.start()
    time.sleep(2.5)  # 2.5 stale times: a beating holder keeps it
    assert "lease" not in got
    stopped = time.monotonic()
    stop.set()
    t.join()
    taker.join(10)
    assert got["at"] - stopped >= 0.9 and got["lease"].still_mine()  # taken a stale time after the last beat
    got["lease"].release()


def test_breakers_of_one_stale_lease_leave_exactly_one_holder(tmp_path):
    _fake_owner(tmp_path / "x", beat=7)
    inside, most, errors = [0], [0], []
    guard = threading.Lock()

    def work():
        try:
            with lease.held(tmp_path / "x", "test") as held:
                with guard:
                    inside[0] += 1
                    most[0] = max(most[0], inside[0])
                time.sleep(0.3)
                held.check()
                with guard:
                    inside[0] -= 1
        except Exception as e:  # reported below
            errors.append(e)

    import os

    os.environ["FIPWC_LEASE_STALE_S"] = "0.5"
    try:
        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
    finally:
        del os.environ["FIPWC_LEASE_STALE_S"]
    assert not errors and most[0] == 1


def test_a_holder_whose_lease_was_taken_stops_before_writing(tmp_path):
    held = lease.acquire(tmp_path / "x", "Shard 0", stale_s=60)
    folder = tmp_path / f"x{lease.SUFFIX}"
    (folder / lease.OWNER).write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "new", "beat": 0}))
    with pytest.raises(StudyError, match=r"Shard 0 lost its lock .* to process 1 on host elsewhere"):
        held.check()
    held.release()
    assert folder.exists()  # the new holder's lease is left alone


def test_without_flock_the_studys_lease_still_keeps_a_second_writer_out(tmp_path, monkeypatch, caplog):
    """As on a file system that ignores flock: the study's writers exclude each other by the lease alone."""
    import logging

    from fipwc_cli import montecarlo
    from tests.test_shards import cfg_for

    caplog.set_level(logging.INFO, logger="fipwc")
    monkeypatch.setattr(montecarlo.lock, "exclusive", lambda *a, **k: nullcontext())
    d = montecarlo.spec_from_cfg(cfg_for(tmp_path)).directory
    p = _holder(d / "_study", 2.0)
    t0 = time.monotonic()
    montecarlo.run_study(cfg_for(tmp_path))
    assert time.monotonic() - t0 > 0.5 and p.wait(10) == 0
    assert f"is being written by process {p.pid} on host" in caplog.text


def test_a_shard_waiting_on_the_studys_lease_says_it_waits_seconds_not_for_the_study(tmp_path, caplog):
    """The study's lease is held only while a shard starts or assembles the study: the waiting shard says so
    instead of "waiting for it to finish" (which read as if it waited for the whole study)."""
    import logging

    from fipwc_cli import montecarlo, study_shards
    from tests.test_shards import cfg_for

    caplog.set_level(logging.INFO, logger="fipwc")
    cfg = cfg_for(tmp_path, "mc.shards=2", "mc.shard=0")
    d = montecarlo.spec_from_cfg(cfg).directory
    p = _holder(d / "_study", 1.0)
    montecarlo.run_study(cfg)
    assert p.wait(10) == 0
    assert f"is being written by process {p.pid}" in caplog.text
    assert study_shards._BRIEF in caplog.text and "waiting for it to finish" not in caplog.text
