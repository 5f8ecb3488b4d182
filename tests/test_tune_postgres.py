"""`fipwc tune` on a real PostgreSQL server: two `fipwc tune` processes, as on two machines (each its own --out,
one storage URL), share one study (one of them is this test process, ``tests/conftest.in_process``, the other a
real `fipwc tune`); a URL that does not connect is one line and exit 2.

The server is the `pgserver` wheel's own PostgreSQL (the `dev` extra), started in this module's temporary
folder and stopped at the end; fipwc reaches it through SQLAlchemy's default `postgresql://` driver, psycopg 3.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import optuna
import pytest
import yaml

from fipwc_cli.tune.storage import shown
from tests.conftest import scaled
from tests.test_tune import FAST, tune  # noqa: F401  (the in-process `fipwc tune` fixture)


@pytest.fixture(scope="module")
def postgres(tmp_path_factory):
    """A PostgreSQL server with an empty database ``fipwc``; its data folder is in a temporary folder."""
    import logging

    import pgserver

    # pgserver logs its clean-up at interpreter exit, after pytest has closed the streams ("I/O operation on
    # closed file" in every test run's output); its warnings still get through.
    logging.getLogger("pgserver").setLevel(logging.WARNING)
    data = tmp_path_factory.mktemp("pg") / "data"
    srv = pgserver.get_server(data, cleanup_mode="stop")
    try:
        srv.psql("CREATE DATABASE fipwc;")
        yield srv
    finally:
        srv.cleanup()
    assert not (data / "postmaster.pid").exists()  # the server was stopped


def _tune(url: str, out: str, worker: int, cwd) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "FIPWC_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.Popen([sys.executable, "-m", "fipwc_cli.cli", "tune", "pd", "--trials", "3", "--runs", "10",
                             *FAST, "--storage", url, "--out", out, f"tune.worker={worker}"],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_processes_share_one_study_on_postgresql(tmp_path, postgres, tune):  # noqa: F811
    url = postgres.get_uri("fipwc")  # postgresql://postgres:@/fipwc?host=<socket folder>
    # B's URL carries a password (the server trusts local users, so it is not checked): fipwc never shows it
    secret = url.replace("postgres:@", "postgres:s3cret@")
    assert secret != url
    urls = {"A": url, "B": shown(secret)}
    b = _tune(secret, "B", 1, tmp_path)  # at once: both create the schema
    code_a, *out_err_a = tune("pd", "--trials", "3", "--runs", "10", *FAST, "--storage", url, "--out", "A",
                              "tune.worker=0")
    out_err_b = b.communicate(timeout=scaled(300))
    for code, (out, err), o in zip((code_a, b.returncode), (out_err_a, out_err_b), "AB", strict=True):
        assert code == 0, err
        assert f"Study 'pd' in {urls[o]}" in out and "s3cret" not in out + err
    assert "***" in urls["B"]
    S = optuna.trial.TrialState
    ts = optuna.load_study(study_name="pd", storage=url).trials
    assert sorted(t.number for t in ts) == list(range(6))  # one numbering across both processes
    assert [t.state for t in ts] == [S.COMPLETE] * 6
    assert sorted(t.user_attrs["worker"] for t in ts) == [0, 0, 0, 1, 1, 1]
    assert len({tuple(sorted(t.params.items())) for t in ts}) == 6  # the workers do not repeat each other
    base = [t for t in ts if t.user_attrs.get("baseline")]
    assert len(base) == 1 and base[0].params["kp_phi"] == pytest.approx(-1.013)  # queued once, by worker 0
    best = max(ts, key=lambda t: t.value)
    by_number = {t.number: t for t in ts}
    infos = {o: json.loads((tmp_path / o / "tune" / "pd" / "best.json").read_text()) for o in "AB"}
    # Each process reports the study as it found it at its end; the one that ended last saw all six trials.
    assert any(i["states"] == {"complete": 6} and i["best"]["number"] == best.number for i in infos.values())
    for o, info in infos.items():
        assert info["storage"] == urls[o] and 3 <= info["trials"] <= 6
        mine = by_number[info["best"]["number"]]
        assert info["best"]["value"] == mine.value and info["best"]["params"] == mine.params
        if info["presets"]:  # withheld only while the baseline (maybe the other process's trial) was running
            preset = yaml.safe_load((tmp_path / o / "conf" / "controller" / "pd_retuned.yaml").read_text())
            assert preset["gains"] == mine.params
        assert not list((tmp_path / o).rglob("*.db"))  # no SQLite file beside the server
        mine_files = [*(tmp_path / o / "tune").rglob("*.json"), *(tmp_path / o / "conf").rglob("*.yaml")]
        assert mine_files and not any("s3cret" in f.read_text() for f in mine_files)
    assert any(i["presets"] for i in infos.values())


def test_a_server_url_that_does_not_connect_is_one_line_exit_2_and_writes_nothing(tmp_path, tune):  # noqa: F811
    code, _, err = tune("pd", "--storage", "postgresql://fipwc:s3cret@127.0.0.1:1/fipwc")  # nothing listens
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("Error: tune.storage='postgresql://fipwc:***@127.0.0.1:1/fipwc' does not connect (")
    assert "s3cret" not in err
    assert "Connection refused" in lines[0]  # the driver's own error is kept
    assert "start the database server or fix the URL" in lines[0]
    assert os.listdir(tmp_path) == []  # no Hydra folder, no study folder, no preset


def test_a_database_missing_on_a_running_server_is_one_line_exit_2(tmp_path, tune, postgres):  # noqa: F811
    url = postgres.get_uri("nosuch")
    code, _, err = tune("pd", "--storage", url)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"Error: tune.storage='{url}' does not connect (")
    assert 'database "nosuch" does not exist' in lines[0] and "createdb" in lines[0]
    assert os.listdir(tmp_path) == []
