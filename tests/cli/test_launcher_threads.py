"""submitit jobs get cpus_per_task from the job's threads: no job takes every core."""

import pytest
import yaml

from fipwc_cli.composition import launcher_overrides
from fipwc_cli.threads import auto_threads

SWEEP = ["controller=zero,pd,lqr,nonlinear"]


@pytest.mark.parametrize("extra,multirun,want", [
    (["hydra/launcher=submitit_local"], True, ["hydra.launcher.cpus_per_task=4"]),  # 16 cores // 4 jobs
    (["hydra/launcher=submitit_local", "hydra.launcher.array_parallelism=2"], True,
     ["hydra.launcher.cpus_per_task=8"]),  # two at a time
    (["hydra/launcher=submitit_local", "threads=3"], True, ["hydra.launcher.cpus_per_task=3"]),
    (["hydra/launcher=submitit_slurm"], True, ["hydra.launcher.cpus_per_task=1"]),  # not the login node's cores
    (["hydra/launcher=submitit_slurm", "threads=6"], True, ["hydra.launcher.cpus_per_task=6"]),
    (["hydra/launcher=slurm"], True, []),  # the preset's own cpus_per_task: 4
    (["hydra/launcher=slurm", "threads=2"], True, ["hydra.launcher.cpus_per_task=2"]),
    (["hydra/launcher=submitit_local", "hydra.launcher.cpus_per_task=5"], True, []),  # the user's value stands
    (["hydra/launcher=joblib"], True, []),  # joblib: n_jobs already divides the cores
    (["hydra/launcher=submitit_local"], False, []),
])
def test_cpus_per_task_follows_threads(extra, multirun, want):
    got = launcher_overrides([*SWEEP, *extra], multirun, cores=16)
    assert got == want
    if got:  # and the job sizes its pools by it
        assert auto_threads({"cpus_per_task": int(got[0].split("=")[1])}, cores=16) == int(got[0].split("=")[1])


# Slow: the default run makes the same submitit_local sweep with this check in
# tests/cli/test_launchers.py::test_mc_multirun_through_submitit_local.
@pytest.mark.slow
def test_submitit_local_jobs_record_cores_per_job(cli):
    import os

    r = cli("mc", "-m", "controller=zero,pd", "hydra/launcher=submitit_local", "--runs", "3", "sim.duration=0.2",
            "--no-progress")
    assert r.returncode == 0, r.stderr
    want = max(1, (os.cpu_count() or 1) // 2)
    confs = sorted((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*/*/.hydra/hydra.yaml"))
    assert len(confs) == 2
    for f in confs:
        assert yaml.safe_load(f.read_text())["hydra"]["launcher"]["cpus_per_task"] == want
