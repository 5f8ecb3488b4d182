"""The Python API (fipwc_cli.api): the CLI's code from Python; a study made by one is reused by the other."""

from __future__ import annotations

import numpy as np
import pytest

import fipwc_cli
from fipwc_cli.controllers.base import Controller
from fipwc_cli.errors import ConfigError, FipwcError

FAST = ["sim.duration=0.2", "threads=1", "mc.bootstrap=20"]


def _stamp(d):
    st = (d / "results.parquet").stat()
    return st.st_ino, st.st_mtime_ns


def test_a_study_made_in_python_is_reused_by_the_cli(tmp_path, in_process):
    s = fipwc_cli.run_study(controller="pd", runs=12, seed=2, overrides=FAST, out=tmp_path / "o")
    assert s.path.parent == tmp_path / "o" / "studies" and s.study_id.startswith("pd-paper-")
    assert len(s.results) == 12 and s.summary["reward"]["runs"] == 12
    assert s.results["reward"].mean() == pytest.approx(s.summary["reward"]["mean"], rel=1e-12)
    before = _stamp(s.path)
    code, out, err = in_process("mc", "--controller", "pd", "--runs", "12", "--seed", "2", "--out",
                                str(tmp_path / "o"), "--no-progress", *FAST)
    assert code == 0 and f"Reusing the stored study {s.study_id}" in out, err
    assert _stamp(s.path) == before


def test_a_study_made_by_the_cli_is_reused_in_python(tmp_path, in_process):
    code, _, err = in_process("mc", "--controller", "lqr", "--runs", "8", "--out", str(tmp_path / "o"),
                                "--no-progress", "disturbance=no_zdot", *FAST)
    assert code == 0, err
    (d,) = (tmp_path / "o" / "studies").iterdir()
    before = _stamp(d)
    s = fipwc_cli.run_study(controller="lqr", runs=8, overrides=["disturbance=no_zdot", *FAST], out=tmp_path / "o")
    assert s.path == d and _stamp(d) == before and len(s.results) == 8


@pytest.mark.parametrize(("kw", "msg"), [
    ({"runs": -1}, "runs must be a positive integer, got -1"),
    ({"controller": "bogus"}, "unknown controller preset 'bogus'"),
    ({"overrides": ["sim.Fmax=3"]}, "unknown config key 'sim.Fmax'; did you mean 'sim.F_max'?"),
    ({"seed": 2**64}, "seed must be an integer in [0, "),
])
def test_bad_arguments_raise_the_clis_one_line_errors_and_write_nothing(tmp_path, kw, msg):
    with pytest.raises(FipwcError) as e:
        fipwc_cli.run_study(**{"runs": 4, **kw}, out=tmp_path / "o")
    assert msg in str(e.value) and "\n" not in str(e.value) and isinstance(e.value, ConfigError)
    assert not (tmp_path / "o").exists()


def test_simulate_returns_the_runs_trajectory_and_its_reward_is_the_studys(tmp_path):
    traj = fipwc_cli.simulate(controller="nonlinear", run=3, seed=1, overrides=["sim.duration=0.5"])
    s = fipwc_cli.run_study(controller="nonlinear", runs=5, seed=1, overrides=["sim.duration=0.5", "threads=1"],
                            out=tmp_path)
    assert len(traj) == 51 and {"t", "phi", "theta", "force", "reward"} <= set(traj.columns)
    want = s.results.set_index("run").loc[3, "reward"]
    assert traj["reward"].sum() == pytest.approx(want, rel=1e-12)


def test_load_controller_and_make_env():
    for spec in ("pd", "adaptive", "shipped:ddpg"):
        ctrl = fipwc_cli.load_controller(spec)
        assert isinstance(ctrl, Controller)
        ctrl.reset(2)
        assert np.asarray(ctrl(np.zeros((2, 6)))).shape == (2,)
    env = fipwc_cli.make_env(disturbance="no_zdot")
    obs, _ = env.reset(seed=0, options={"run": 0})
    assert obs.shape == (6,) and not env.unwrapped.scenario.disturbance.zdot.enabled
