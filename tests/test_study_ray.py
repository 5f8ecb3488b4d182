"""``mc.backend=ray`` (fipwc_cli/study_ray.py): a study's chunks as Ray tasks give the one-process study bit for bit.

A local Ray instance with 2 CPUs (``ray.init(num_cpus=2)``, as ``mc.ray_address=null`` starts it) computes a PD
study and an MPC study of a few runs; their results and parts equal the one-process studies', and the summary
records the compute time of every part. Skipped where Ray is not installed (it is in the dev extra).
"""

from __future__ import annotations

import json

import pandas as pd
import pytest

from fipwc_cli.errors import UserError
from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import store
from fipwc_cli.results.schema import REPRODUCIBLE
from fipwc_cli.validate import compose

ray = pytest.importorskip("ray")


def _cfg(root, *extra):
    return compose([f"mc.studies_dir={root}", "sim.duration=0.2", "mc.progress=false", "mc.bootstrap=10", *extra])


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)  # the driver's own instance: reused
    yield
    ray.shutdown()


@pytest.mark.parametrize("controller, runs, chunk", [("pd", 30, 5), ("mpc", 4, 1)])
def test_a_ray_study_is_the_one_process_study(tmp_path, local_ray, controller, runs, chunk):
    base = [f"controller={controller}", f"mc.runs={runs}", f"mc.chunk_size={chunk}"]
    one = run_study(_cfg(tmp_path / "one", *base))
    on_ray = run_study(_cfg(tmp_path / "ray", *base, "mc.backend=ray", "mc.workers=2"))
    assert one.name == on_ray.name  # the backend is not part of the identity
    a, b = store.read_results(one), store.read_results(on_ray)
    pd.testing.assert_frame_equal(a[REPRODUCIBLE], b[REPRODUCIBLE], check_exact=True)
    if controller == "mpc":  # MPC's solve_time_s is a wall clock: measured, so not the same twice
        assert (a["solve_time_s"] > 0).all() and (b["solve_time_s"] > 0).all() and (a["solver_iterations"] > 0).all()
    else:  # every other column is the same bits, and so is each part file
        pd.testing.assert_frame_equal(a, b, check_exact=True)
        for c in range(runs // chunk):
            assert store.part_path(one, c).read_bytes() == store.part_path(on_ray, c).read_bytes()
    compute = json.loads((on_ray / store.SUMMARY_JSON).read_text())["compute"]
    assert compute["parts_timed"] == runs // chunk and compute["cpu_s"] > 0


def test_a_ray_address_that_nobody_answers_is_one_line(tmp_path):
    if ray.is_initialized():
        ray.shutdown()
    with pytest.raises(UserError, match=r"mc.ray_address='127.0.0.1:1': no Ray cluster answers there") as e:
        run_study(_cfg(tmp_path, "mc.runs=2", "mc.backend=ray", "mc.ray_address=127.0.0.1:1"))
    assert "\n" not in str(e.value)
    assert not any(store.part_files(d) for d in tmp_path.glob("*"))
