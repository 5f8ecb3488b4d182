"""Hydra's Ray launcher: `hydra/launcher=ray_local` gives each job a Ray task of the job's
threads, and an `mc` and a `train` multirun on a local Ray instance of 2 CPUs give the basic launcher's results
bit for bit.

The runs need the `ray` extra (`pip install -e ".[ray]"`: hydra-ray-launcher 1.2.2, which pins cloudpickle<3), so
they are marked slow and skip where it is not installed; the rule for a task's CPUs runs everywhere.
"""

from __future__ import annotations

import importlib.util
import io
import zipfile

import pandas as pd
import pytest
import yaml

from fipwc_cli.composition import launcher_overrides
from fipwc_cli.threads import auto_threads

SWEEP = ["controller=zero,pd,lqr,nonlinear"]
KEY = "++hydra.launcher.ray.remote.num_cpus"


@pytest.mark.parametrize("extra,multirun,want", [
    (["hydra/launcher=ray_local"], True, [f"{KEY}=4"]),  # 16 cores // 4 jobs
    (["hydra/launcher=ray_local", "hydra.launcher.ray.init.num_cpus=2"], True, [f"{KEY}=1"]),  # its own cores
    (["hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=8"], True, [f"{KEY}=2"]),  # the plugin's own
    (["hydra/launcher=ray_local", "threads=3"], True, [f"{KEY}=3"]),
    (["hydra/launcher=ray_local", "hydra.launcher.ray.init.address=auto"], True, [f"{KEY}=1"]),  # a cluster
    (["hydra/launcher=ray_local", "hydra.launcher.ray.remote.num_cpus=5"], True, []),  # the user's value stands
    (["hydra/launcher=ray_local"], False, []),
])
def test_a_ray_task_gets_the_jobs_threads(extra, multirun, want):
    got = launcher_overrides([*SWEEP, *extra], multirun, cores=16)
    assert got == want
    if got:  # and the job sizes its pools by it
        n = int(got[0].split("=")[1])
        assert auto_threads({"ray": {"init": {}, "remote": {"num_cpus": n}}}, cores=16) == n


needs_ray = pytest.mark.skipif(importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
                               reason="needs the ray extra: pip install -e '.[ray]'")
RAY = ["hydra/launcher=ray_local", "hydra.launcher.ray.init.num_cpus=2"]
TINY_TRAIN = ["agent.total_timesteps=120", "agent.learning_starts=60", "agent.actor_layers=[8]",
              "agent.critic_layers=[8]", "agent.batch_size=16", "train.eval_freq=120", "train.eval_runs=2",
              "train.checkpoint_freq=120", "sim.duration=0.5", "train.tensorboard=false", "--no-progress"]


def _twice(tmp_path, args):
    """Run ``fipwc ARGS`` with the basic launcher and on local Ray, each in its own folder; returns the folders."""
    from tests.conftest import run_cli

    dirs = {}
    for name, extra in (("basic", []), ("ray", RAY)):
        d = tmp_path / name
        d.mkdir()
        r = run_cli([*args, *extra], d, timeout=300)
        assert r.returncode == 0, r.stderr
        if name == "ray":
            assert "Ray Launcher is launching 2 jobs" in r.stdout + r.stderr
            assert "Started a local Ray instance" in r.stdout + r.stderr
        dirs[name] = d
    return dirs


@pytest.mark.slow
@needs_ray
def test_mc_multirun_on_ray_equals_the_basic_launcher(tmp_path):
    d = _twice(tmp_path, ["mc", "-m", "controller=zero,pd", "--runs", "5", "sim.duration=0.2", "--no-progress"])
    studies = {k: sorted(p.name for p in (v / "outputs" / "studies").iterdir()) for k, v in d.items()}
    assert studies["ray"] == studies["basic"] and [s.split("-")[0] for s in studies["ray"]] == ["pd", "zero"]
    for s in studies["ray"]:
        a, b = (pd.read_parquet(v / "outputs" / "studies" / s / "results.parquet") for v in d.values())
        assert len(a) == 5
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    # each Ray task was given one of the two CPUs
    confs = sorted((d["ray"] / "outputs" / "multirun" / "mc").glob("*/*/*/.hydra/hydra.yaml"))
    assert len(confs) == 2
    assert all(yaml.safe_load(c.read_text())["hydra"]["launcher"]["ray"]["remote"] == {"num_cpus": 1} for c in confs)


def _weights(model_zip):
    import torch

    with zipfile.ZipFile(model_zip) as z:
        return torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)


@pytest.mark.slow
@needs_ray
def test_train_multirun_on_ray_equals_the_basic_launcher(tmp_path):
    import torch

    d = _twice(tmp_path, ["train", "-m", "seed=0,1", *TINY_TRAIN])
    for s in (0, 1):
        a, b = (v / "outputs" / "models" / f"ddpg-seed{s}" for v in d.values())
        assert (a / "evaluations.csv").read_text() == (b / "evaluations.csv").read_text()
        wa, wb = _weights(a / "model.zip"), _weights(b / "model.zip")
        assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    w0, w1 = (_weights(d["ray"] / "outputs" / "models" / f"ddpg-seed{s}" / "model.zip") for s in (0, 1))
    assert not all(torch.equal(w0[k], w1[k]) for k in w0)  # two seeds, two different policies


def test_a_launcher_whose_plugin_is_missing_is_one_line_exit_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from fipwc_cli.cli import main
    from fipwc_cli.validate import LAUNCHER_PLUGINS

    monkeypatch.setitem(LAUNCHER_PLUGINS, "ray_local", ("hydra_nosuch_launcher", "ray"))  # as without the extra
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(["mc", "-m", "controller=zero,pd", "hydra/launcher=ray_local", "--runs", "3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1, err
    assert err[0].startswith("Error: hydra/launcher=ray_local needs Hydra's hydra-nosuch-launcher plugin") and \
        'pip install -e ".[ray]"' in err[0]
    assert list(tmp_path.iterdir()) == []
