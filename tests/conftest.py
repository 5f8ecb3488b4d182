"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_cli(args: list[str], cwd: Path, timeout: float = 300, env: dict | None = None
            ) -> subprocess.CompletedProcess:
    """Run ``fipwc ARGS`` in a subprocess (a real process: real Hydra, real exit codes)."""
    e = {**os.environ, "PYTHONUNBUFFERED": "1"}
    e.pop("HYDRA_FULL_ERROR", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "fipwc_cli.cli", *args], cwd=cwd, env=e, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def cli(tmp_path):
    """``cli(*args)`` runs fipwc in a fresh working directory ``tmp_path``."""

    def _run(*args: str, **kw) -> subprocess.CompletedProcess:
        return run_cli(list(args), tmp_path, **kw)

    _run.cwd = tmp_path
    return _run
