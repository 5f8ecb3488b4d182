"""A study folder read as a dataset by DuckDB and polars: each run once."""

import os

import pandas as pd
import pytest

from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import manifest, store
from fipwc_cli.validate import compose

duckdb = pytest.importorskip("duckdb")
pl = pytest.importorskip("polars")


def cfg_for(tmp_path, *extra):
    return compose([f"mc.studies_dir={tmp_path / 'studies'}", "mc.runs=25", "mc.chunk_size=10",
                    "sim.duration=0.3", "mc.progress=false", "mc.bootstrap=200", *extra])


def _counts(studies) -> dict:
    glob = f"{studies}/**/*.parquet"
    d = duckdb.sql(f"select count(*), count(distinct (study, run)) from read_parquet('{glob}')").fetchall()[0]
    p = pl.read_parquet(glob)
    return {"duckdb": d, "polars": (p.height, p.select(pl.struct("study", "run").n_unique()).item())}


def test_duckdb_and_polars_read_each_run_once(tmp_path):
    a = run_study(cfg_for(tmp_path))
    b = run_study(cfg_for(tmp_path, "controller=zero"))
    studies = tmp_path / "studies"
    assert len(store.part_files(a)) == 3  # the parts are kept (resume, rebuild), but not as *.parquet
    assert _counts(studies) == {"duckdb": (50, 50), "polars": (50, 50)}
    # one study folder, and results.parquet directly, give the same rows as fipwc's own reader
    ref = store.read_results(a)
    one = pl.read_parquet(f"{a}/**/*.parquet").to_pandas()
    pd.testing.assert_frame_equal(one, ref, check_dtype=False)
    got = duckdb.sql(f"select * from read_parquet('{b}/results.parquet') order by run").df()
    pd.testing.assert_frame_equal(got, store.read_results(b), check_dtype=False)
    # an unfinished study reads as nothing, not as part of its runs (as with pandas.read_parquet)
    (b / store.RESULTS).unlink()
    assert _counts(studies) == {"duckdb": (25, 25), "polars": (25, 25)}


def test_an_older_study_has_its_parts_renamed_and_is_reused(tmp_path, caplog):
    d = run_study(cfg_for(tmp_path))
    ref = store.read_results(d)
    # the layout an older fipwc wrote: parts named part-NNNNN.parquet, and listed so in the manifest
    m = manifest.load(d)
    for f in store.part_files(d):
        os.replace(f, f.with_name(f.name.removesuffix(".part")))
    m["parts"] = {k.removesuffix(".part"): e for k, e in m["parts"].items()}
    manifest.save(d, m)
    assert duckdb.sql(f"select count(*) from read_parquet('{d}/**/*.parquet')").fetchall()[0] == (50,)
    caplog.set_level("INFO")
    assert run_study(cfg_for(tmp_path)) == d
    assert "its parts were renamed to part-*.parquet.part" in caplog.text and "Reusing the stored study" in caplog.text
    assert duckdb.sql(f"select count(*) from read_parquet('{d}/**/*.parquet')").fetchall()[0] == (25,)
    assert sorted(manifest.load(d)["parts"]) == [f"part-0000{i}.parquet.part" for i in range(3)]
    # the renamed parts still verify: a lost results.parquet is rebuilt from them, without recomputing a chunk
    before = store.part_path(d, 0).stat().st_mtime_ns
    (d / store.RESULTS).unlink()
    pd.testing.assert_frame_equal(store.read_results(run_study(cfg_for(tmp_path, "mc.resume=true"))), ref,
                                  check_exact=True)
    assert store.part_path(d, 0).stat().st_mtime_ns == before
