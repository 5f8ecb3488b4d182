"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# The end-to-end tier (marker ``e2e``): real `fipwc` processes, signals and kills, launchers, training and tuning
# runs, the wheel, other libraries' readers. Every file under tests/cli/ is in it, and these. `pytest -n 2` (the
# quick loop) leaves them out; the README's test command and CI (`-m 'not slow'`) run them.
E2E_FILES = frozenset({
    "test_ce_planner.py", "test_es.py", "test_faults_train.py", "test_faults_tune.py", "test_foreign_files.py",
    "test_interop.py", "test_paper_setting.py", "test_study_ray.py", "test_tensorboard.py", "test_train.py",
    "test_tune.py", "test_tune_out.py", "test_tune_postgres.py", "test_unbounded.py", "test_workers.py", "test_zoo.py",
})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.parent.name == "cli" or item.path.name in E2E_FILES:
            item.add_marker(pytest.mark.e2e)


def timeout_scale() -> float:
    """How much slower than an idle machine this one is now: the 1-minute load per core (at least 1), times
    ``FIPWC_TEST_TIMEOUT_SCALE`` if set. CLI timeouts are multiplied by it, so a loaded machine (a load of 12
    on 2 cores) gives a slow correct run more time instead of failing it."""
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        load = 0.0
    return max(1.0, load / (os.cpu_count() or 1)) * float(os.environ.get("FIPWC_TEST_TIMEOUT_SCALE") or 1.0)


def scaled(seconds: float) -> float:
    """A test timeout of ``seconds`` on an idle machine, scaled by :func:`timeout_scale`."""
    return seconds * timeout_scale()


def run_cli(args: list[str], cwd: Path, timeout: float = 300, env: dict | None = None
            ) -> subprocess.CompletedProcess:
    """Run ``fipwc ARGS`` in a subprocess (a real process: real Hydra, real exit codes); ``timeout`` is for an
    idle machine and is scaled by the load (:func:`scaled`)."""
    e = {**os.environ, "PYTHONUNBUFFERED": "1"}
    e.pop("HYDRA_FULL_ERROR", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "fipwc_cli.cli", *args], cwd=cwd, env=e, capture_output=True,
                          text=True, timeout=scaled(timeout))


@pytest.fixture
def cli(tmp_path):
    """``cli(*args)`` runs fipwc in a fresh working directory ``tmp_path``."""

    def _run(*args: str, **kw) -> subprocess.CompletedProcess:
        return run_cli(list(args), tmp_path, **kw)

    _run.cwd = tmp_path
    return _run


@pytest.fixture
def in_process(tmp_path, monkeypatch, capsys):
    """``in_process(*args)`` runs ``fipwc ARGS`` in this process (real Hydra, no interpreter start-up: the
    mechanics take seconds) in ``tmp_path``, one thread; returns (exit code, stdout, stderr)."""
    run = in_process_runner(monkeypatch, capsys)
    return lambda *args: run(list(args), tmp_path)


def in_process_runner(monkeypatch, capsys):
    """``run(args, cwd)``: ``fipwc ARGS`` in this process in folder ``cwd`` (see :func:`in_process`)."""
    from fipwc_cli.cli import main

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.setenv("FIPWC_THREADS", os.environ.get("FIPWC_THREADS", "1"))  # restored after the test

    def _run(args: list[str], cwd: Path) -> tuple[int, str, str]:
        monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            main(list(args))
            code = 0
        except SystemExit as e:
            code = int(e.code or 0)
        out = capsys.readouterr()
        return code, out.out, out.err

    return _run
