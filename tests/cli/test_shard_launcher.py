"""A sharded study through a Hydra multirun over the shard index, with the submitit_local launcher (jobs as local
subprocesses, as submitit_slurm makes them SLURM jobs): the last shard assembles the study, and it is the
one-process study bit for bit."""

import pandas as pd

from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import store
from fipwc_cli.validate import compose

FAST = ["sim.duration=0.2", "mc.chunk_size=4", "mc.bootstrap=20"]


def test_a_submitit_multirun_over_the_shards_assembles_the_one_process_study(cli, tmp_path):
    r = cli("mc", "-m", "controller=pd", "mc.shards=2", "mc.shard=0,1", "hydra/launcher=submitit_local",
            "--runs", "16", "--no-progress", *FAST)
    assert r.returncode == 0, r.stderr
    (d,) = sorted((cli.cwd / "outputs" / "studies").iterdir())
    assert len(list((cli.cwd / "outputs" / "multirun" / "mc").glob("*/*/.submitit/*/*_log.out"))) == 2
    one = run_study(compose(["controller=pd", "mc.runs=16", f"mc.studies_dir={tmp_path / 'one'}",
                             "mc.progress=false", *FAST]))
    assert one.name == d.name
    pd.testing.assert_frame_equal(store.read_results(d), store.read_results(one), check_exact=True)
    assert sorted(p.name for p in (d / "_shards").glob("*.json")) == ["shard-0000-of-0002.json",
                                                                       "shard-0001-of-0002.json"]
