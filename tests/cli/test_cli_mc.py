"""`fipwc mc` and `fipwc simulate` end to end, in real subprocesses through real Hydra."""

import json
import os
import subprocess
import sys
from pathlib import Path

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
    from fipwc_cli.cli_options import presets

    groups = "controller: " + ", ".join(presets("controller"))  # every shipped preset, listed from conf/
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
    # The episode reward is printed (the sum of the per-step column) ...
    assert f"Episode reward {traj['reward'].sum():,.4f} (pd, paper, seed 0 run 2, 50 steps" in r.stdout
    # ... and every column is in the documented trajectory schema, with its unit (rates in rad/s, not deg/s)
    page = (Path(__file__).resolve().parents[2] / "docs" / "results.md").read_text()
    table = page.split("\n## Trajectory schema", 1)[1].split("\n#", 1)[0]
    rows = {c.strip(): line.split("|")[3].strip() for line in table.splitlines() if line.startswith("| ")
            for c in line.split("|")[1].split(",")}
    assert set(traj.columns) == set(rows) - {"column"}
    assert rows["d_phidot"] == rows["d_thetadot"] == "rad/s" and rows["force"] == "N" and rows["t"] == "s"


def test_mc_off_a_terminal_logs_progress_summary_and_paths_under_out(cli, capsys):
    """`--out DIR` holds every output; off a terminal the progress comes as
    lines (about every 10%), and they, the summary and the study's path reach Hydra's mc.log; `fipwc studies`
    lists the study and `fipwc studies show` prints its summary."""
    from fipwc_cli.cli import main

    r = cli("mc", "--runs", "6", "--chunk-size", "2", "--out", "res", "sim.duration=0.2", "mc.bootstrap=50")
    assert r.returncode == 0, r.stderr
    assert not (cli.cwd / "outputs").exists() and (cli.cwd / "res" / "studies").is_dir()
    (log,) = (cli.cwd / "res" / "mc").glob("*/*/mc.log")
    text = log.read_text()
    for where in (r.stdout, text):
        assert "pd / paper: 120/120 run-steps (100%)" in where
        assert "Study written to res/studies/pd-paper-" in where
    assert 5 <= r.stdout.count("run-steps (") <= 11  # about every 10%, not every step
    assert "pd / paper, 6 runs, seed 0: mean " in text  # the summary, in the log as one line
    (study,) = (cli.cwd / "res" / "studies").iterdir()
    main(["studies", "--out", str(cli.cwd / "res")])
    listed = capsys.readouterr().out
    assert study.name in listed and "controller" in listed and "mean reward" in listed
    main(["studies", "show", study.name[:10], "--studies-dir", str(cli.cwd / "res" / "studies")])
    shown = capsys.readouterr().out
    assert "pd / paper  (6 runs, seed 0)" in shown and str(study) in shown


def test_a_reused_study_does_not_claim_a_write(in_process):
    args = ["mc", "--runs", "3", "sim.duration=0.1", "--no-progress", "threads=1"]
    code, out, err = in_process(*args)
    assert code == 0 and "Study written to outputs/studies/pd-paper-" in out, err
    code, out, err = in_process(*args)
    assert code == 0 and "Reusing the stored study" in out and "Study written to" not in out, out
    assert "Study folder (stored, not rewritten): outputs/studies/pd-paper-" in out
