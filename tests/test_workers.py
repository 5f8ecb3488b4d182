"""Workers and threads do not change a number.

* ``mc.workers=2`` (two spawned worker processes) and ``mc.workers=1`` (in process) write identical Parquet
  rows, part by part, and identical summaries (docs/reliability.md: results do not depend on chunk size,
  workers or resumption).
* The numba parallel step kernel equals the serial one bit for bit on ≥ 512 runs with 2 threads, and
  the engine's per-step kernel (parallel for such batches when a core is free) gives the same bits with 1 thread.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd

from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import store
from fipwc_cli.validate import compose
from tests.conftest import REPO

N_PARALLEL = 1024  # ≥ PARALLEL_MIN_RUNS (512)


def _study(tmp_path, workers: int):
    cfg = compose([f"mc.studies_dir={tmp_path / f'workers{workers}'}", "mc.runs=40", "mc.chunk_size=10",
                   f"mc.workers={workers}", "sim.duration=0.5", "mc.progress=false", "mc.bootstrap=100"])
    return run_study(cfg)


def test_two_workers_write_the_same_rows_as_one(tmp_path):
    d1, d2 = _study(tmp_path, 1), _study(tmp_path, 2)
    assert d1.name == d2.name  # the same study identity
    a, b = store.read_results(d1), store.read_results(d2)
    assert len(a) == 40 and a["run"].tolist() == list(range(40))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    for c in range(4):
        pd.testing.assert_frame_equal(store.read_part(store.part_path(d1, c)),
                                      store.read_part(store.part_path(d2, c)), check_exact=True)
    s1, s2 = (json.loads((d / store.SUMMARY_JSON).read_text()) for d in (d1, d2))
    # The compute time is a measurement of each run, not a number of the study: every part recorded one.
    c1, c2 = s1.pop("compute"), s2.pop("compute")
    assert s1 == s2 and c1["parts_timed"] == c2["parts_timed"] == 4 and c1["cpu_s"] > 0 and c2["cpu_s"] > 0
    assert a["reward"].nunique() == 40  # the runs differ from each other: a shifted stream would show


def _parallel_equals_serial() -> None:
    """The check itself; needs numba's pool to allow 2 threads (NUMBA_NUM_THREADS ≥ 2)."""
    from types import SimpleNamespace

    import numba

    from fipwc_cli import kernel
    from fipwc_cli.disturbances import OUDisturbance
    from fipwc_cli.kernel import transition
    from fipwc_cli.model.params import PlantParams, SimParams
    from fipwc_cli.threads import PARALLEL_MIN_RUNS
    from fipwc_cli.transition import RewardSpec

    assert N_PARALLEL >= PARALLEL_MIN_RUNS
    rng = np.random.default_rng(512)
    n = N_PARALLEL
    x = np.empty((n, 6))
    x[:, 0] = rng.normal(0, 1, n)
    x[:, [1, 3, 5]] = rng.normal(0, 3, (n, 3))
    x[:, [2, 4]] = rng.uniform(-np.pi, np.pi, (n, 2))
    x[:8, 1] = 5e8  # a few runs that diverge (2e9 after the sample) and a non-finite one
    x[8, 3] = np.nan
    y = rng.normal(0, 0.3, (n, 3))
    y[:8, 0] = 2e9
    F = rng.normal(0, 10, n)
    nom = PlantParams()
    p = nom.replace(**{k: np.abs(getattr(nom, k) * (1 + 0.5 * rng.standard_normal(n)))
                       for k in ("k1", "k2", "b1", "b2", "b3")})
    spec = RewardSpec()

    def run(parallel: bool):
        """transition() through the engine's per-step kernel, forced parallel or serial."""
        old = kernel.Chunk._parallel_steps
        kernel.Chunk._parallel_steps = lambda self: parallel
        try:
            got = transition(x, F, p, y, 0.01, spec)
            assert (kernel.Chunk(SimpleNamespace(sim=SimParams(), reward=spec, disturbance=OUDisturbance()), p,
                                 np.zeros((n, 1, 3)))._parallel_steps() is parallel)
            return got
        finally:
            kernel.Chunk._parallel_steps = old

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(2)
        assert numba.get_num_threads() == 2
        par = run(True)
        assert numba.threading_layer()  # the parallel pool really ran (raises if it never started)
        numba.set_num_threads(1)
        ser = run(False)
        par_1 = run(True)
    finally:
        numba.set_num_threads(before)
    assert ser[2][:9].all() and not ser[2][9:].any()
    for got in (par, par_1):
        np.testing.assert_array_equal(got[0].view(np.uint64), ser[0].view(np.uint64))  # bit for bit, NaN too
        np.testing.assert_array_equal(got[1].view(np.uint64), ser[1].view(np.uint64))
        np.testing.assert_array_equal(got[2], ser[2])


def test_parallel_kernel_equals_serial_bit_for_bit_with_two_threads():
    import numba

    if numba.config.NUMBA_NUM_THREADS >= 2:
        _parallel_equals_serial()
        return
    # This process's numba pool was capped at 1 thread (NUMBA_NUM_THREADS=1): check in a child with 2.
    env = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    code = "from tests.test_workers import _parallel_equals_serial; _parallel_equals_serial(); print('ok')"
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stdout + r.stderr
