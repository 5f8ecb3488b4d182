"""`fipwc mc` and `fipwc simulate` end to end, in real subprocesses through real Hydra."""

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from fipwc_cli.results.schema import COLUMNS

FAST = ["sim.duration=0.2", "--no-progress"]


def test_help_lists_commands_and_groups_without_importing_torch():
    code = ("import sys\nfrom typer.testing import CliRunner\nfrom fipwc_cli.cli import app\n"
            "r = CliRunner().invoke(app, ['--help'])\nprint(r.output)\n"
            "assert 'torch' not in sys.modules, 'torch imported'\n")
    env = {**os.environ, "COLUMNS": "200"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 0, out.stderr
    groups = "controller: best, ddpg, lqr, nonlinear, pd, pd_paper_fit, pd_textbook, pd_tuned, policy, zero"
    for word in ("mc", "simulate", "disturbance: no_zdot, none, paper", groups):
        assert word in out.stdout


def test_mc_help_lists_options(cli):
    r = cli("mc", "--help")
    assert r.returncode == 0
    for opt in ("--runs", "--controller", "--seed", "--resume", "--multirun", "--chunk-size"):
        assert opt in r.stdout


def test_mc_runs_a_study_under_hydra(cli):
    r = cli("mc", "--runs", "12", "--chunk-size", "5", "--controller", "lqr", "--seed", "3", *FAST)
    assert r.returncode == 0, r.stderr
    studies = list((cli.cwd / "outputs" / "studies").iterdir())
    assert len(studies) == 1 and studies[0].name.startswith("lqr-paper-")
    df = pd.read_parquet(studies[0] / "results.parquet")
    assert list(df.columns) == COLUMNS and len(df) == 12 and set(df["seed"]) == {3}
    s = json.loads((studies[0] / "_summary.json").read_text())
    assert len(pd.read_parquet(studies[0])) == 12  # the study folder reads as its runs
    assert s["reward"]["runs"] == 12
    assert f"Study written to outputs/studies/{studies[0].name}" in r.stdout
    hydra_dirs = list((cli.cwd / "outputs" / "mc").glob("*/*/.hydra"))
    assert len(hydra_dirs) == 1
    overrides = (hydra_dirs[0] / "overrides.yaml").read_text()
    assert "mc.runs=12" in overrides and "controller=lqr" in overrides


def test_multirun_sweeps_one_study_per_combination(cli):
    r = cli("mc", "-m", "controller=pd,lqr", "disturbance=paper,no_zdot", "--runs", "4", *FAST)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name.rsplit("-", 1)[0] for p in (cli.cwd / "outputs" / "studies").iterdir())
    assert names == ["lqr-no_zdot", "lqr-paper", "pd-no_zdot", "pd-paper"]
    assert len(list((cli.cwd / "outputs" / "multirun").glob("mc/*/*/*/.hydra"))) == 4


def test_simulate_writes_trajectory_and_figures(cli):
    r = cli("simulate", "--controller", "pd", "--run", "2", "--gif", "sim.duration=0.5")
    assert r.returncode == 0, r.stderr
    (out,) = list((cli.cwd / "outputs" / "simulate").glob("*/*"))
    for f in ("trajectory.parquet", "angles.png", "force.png", "motion.png", "disturbances.png",
              "episode.gif", "config.yaml", "episode.md"):
        assert (out / f).stat().st_size > 0, f
    traj = pd.read_parquet(out / "trajectory.parquet")
    assert len(traj) == 51 and traj["t"].iloc[-1] == pytest.approx(0.5)
