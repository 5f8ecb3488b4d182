"""Fault injection through real processes (issue 23): a SIGKILLed parent's workers, SIGTERM and an ignored SIGINT
in training, option contradictions. Kept small: tiny studies and a few hundred training steps.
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
