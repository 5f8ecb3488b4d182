"""Study storage: schema, atomic parts, resume bit-identity, chunk invariance, summaries."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from fipwc_cli.montecarlo import run_study, spec_from_cfg
from fipwc_cli.results import store
from fipwc_cli.results.schema import COLUMNS
from fipwc_cli.results.summary import bootstrap_mean_ci, reward_stats
from fipwc_cli.validate import compose


def cfg_for(tmp_path, *extra):
    return compose([f"mc.studies_dir={tmp_path / 'studies'}", "mc.runs=25", "mc.chunk_size=10",
                    "sim.duration=0.3", "mc.progress=false", "mc.bootstrap=200", *extra])


def test_study_writes_schema_summary_and_config(tmp_path):
    d = run_study(cfg_for(tmp_path))
    df = store.read_results(d)
    assert list(df.columns) == COLUMNS
    assert len(df) == 25 and df["run"].tolist() == list(range(25))
    assert sorted(p.name for p in (d / "_parts").iterdir()) == [f"part-0000{i}.parquet.part" for i in range(3)]
    assert (d / "_config.yaml").read_text().count("controller:") == 1
    s = json.loads((d / "_summary.json").read_text())
    assert s["reward"]["mean"] == pytest.approx(df["reward"].mean())
    assert s["reward"]["median"] == pytest.approx(df["reward"].median())
    assert s["reward"]["diverged"] == int(df["diverged"].sum())
    assert "| median |" in (d / "_summary.md").read_text()
    # pandas reads the study folder as exactly its runs (the _-prefixed files are skipped)
    pd.testing.assert_frame_equal(pd.read_parquet(d), df)
    assert not list(d.rglob("*.tmp-*"))


def test_resume_is_bit_identical_and_chunk_size_does_not_matter(tmp_path):
    ref = store.read_results(run_study(cfg_for(tmp_path)))
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    # lose one finished chunk and the combined file, as a killed run would, then resume
    store.part_path(d, 1).unlink()
    (d / "results.parquet").unlink()
    (d / "_parts" / ".part-00002.parquet.tmp-999").write_bytes(b"half a file")
    assert pd.read_parquet(d).shape == (0, 0)  # an unfinished study does not read as (partial) data
    before = store.part_path(d, 0).stat().st_mtime_ns
    resumed = store.read_results(run_study(cfg_for(tmp_path, "mc.resume=true")))
    assert store.part_path(d, 0).stat().st_mtime_ns == before  # finished chunk was skipped
    pd.testing.assert_frame_equal(ref, resumed, check_exact=True)
    assert not list(d.rglob("*.tmp-*"))
    other = store.read_results(run_study(cfg_for(tmp_path / "b", "mc.chunk_size=7")))
    pd.testing.assert_frame_equal(ref, other, check_exact=True)


def test_study_identity_ignores_presentation_but_not_physics(tmp_path):
    a = spec_from_cfg(cfg_for(tmp_path))
    b = spec_from_cfg(cfg_for(tmp_path, "mc.chunk_size=3", "mc.progress=true"))
    c = spec_from_cfg(cfg_for(tmp_path, "sim.F_max=10"))
    d = spec_from_cfg(cfg_for(tmp_path, "controller=lqr"))
    assert a.study == b.study
    assert len({a.study, c.study, d.study}) == 3
    assert d.study.startswith("lqr-paper-")


def test_corrupt_part_is_reported_in_one_line(tmp_path):
    f = tmp_path / "x.parquet"
    f.write_bytes(b"PAR1 not really")
    with pytest.raises(store.StudyError) as e:
        store.read_part(f)
    assert "corrupt Parquet file" in str(e.value) and "\n" not in str(e.value)


def test_non_finite_values_never_reach_a_file(tmp_path):
    df = pd.DataFrame({"reward": [1.0, np.inf]})
    with pytest.raises(store.StudyError, match="non-finite"):
        store.finite_check(df)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "a.parquet"

    def boom(p):
        p.write_bytes(b"partial")
        raise OSError("disk full")

    with pytest.raises(OSError):
        store.atomic_write(target, boom)
    assert list(tmp_path.iterdir()) == []


def test_reward_stats_against_numpy():
    r = np.random.default_rng(0).normal(-100, 30, size=500)
    s = reward_stats(r, np.zeros(500, bool), resamples=500)
    assert s["mean"] == pytest.approx(r.mean())
    assert s["std"] == pytest.approx(r.std(ddof=1))
    assert s["p05"] == pytest.approx(np.percentile(r, 5))
    assert s["ci95_low"] < s["mean"] < s["ci95_high"]
    # the CI's width is close to 2·1.96·σ/√n for a normal sample
    assert s["ci95_high"] - s["ci95_low"] == pytest.approx(2 * 1.96 * 30 / np.sqrt(500), rel=0.2)


def test_bootstrap_is_seeded():
    r = np.random.default_rng(1).exponential(size=100)
    assert bootstrap_mean_ci(r, 300, seed=3) == bootstrap_mean_ci(r, 300, seed=3)
    assert bootstrap_mean_ci(r, 300, seed=3) != bootstrap_mean_ci(r, 300, seed=4)  # the seed is used


@pytest.mark.parametrize("n, resamples, level", [(100, 300, 0.95), (1000, 700, 0.9)])
def test_bootstrap_matches_scipy(n, resamples, level):
    """The written-out percentile bootstrap is scipy.stats.bootstrap's, to round-off (same generator calls)."""
    from scipy import stats

    r = np.random.default_rng(n).exponential(size=n)
    ref = stats.bootstrap((r,), np.mean, n_resamples=resamples, confidence_level=level, method="percentile",
                          random_state=np.random.default_rng(5), vectorized=True).confidence_interval
    lo, hi = bootstrap_mean_ci(r, resamples, seed=5, level=level)
    assert lo == pytest.approx(ref.low, rel=1e-12) and hi == pytest.approx(ref.high, rel=1e-12)
    assert lo != pytest.approx(bootstrap_mean_ci(r, resamples, seed=6, level=level)[0], rel=1e-12)


def test_parquet_types_match_schema(tmp_path):
    d = run_study(cfg_for(tmp_path))
    schema = pq.read_schema(d / "results.parquet")
    assert str(schema.field("run").type) == "int64"
    assert str(schema.field("diverged").type) == "bool"


def test_policy_study_identity_follows_the_model_content(tmp_path):
    import shutil

    from fipwc_cli.controllers.policy import resolve_path

    a = spec_from_cfg(cfg_for(tmp_path, "controller=ddpg"))
    copy = tmp_path / "copy.zip"
    shutil.copyfile(resolve_path("shipped:ddpg"), copy)
    b = spec_from_cfg(cfg_for(tmp_path, "controller=ddpg", f"controller.path={copy}"))
    assert a.study.split("-")[-1] == b.study.split("-")[-1]  # same bytes, same numbers
    copy.write_bytes(copy.read_bytes() + b"\0")
    c = spec_from_cfg(cfg_for(tmp_path, "controller=ddpg", f"controller.path={copy}"))
    assert c.study != b.study


def test_evaluate_shipped_and_mc_preset_are_one_study(tmp_path):
    """`fipwc evaluate shipped:ddpg` (controller=policy, no label) and `fipwc mc -c ddpg`
    (the preset, labelled ddpg) apply the same file, so they get the same study id and share a folder."""
    ev = spec_from_cfg(cfg_for(tmp_path, "controller=policy", "controller.path='shipped:ddpg'"))
    mc = spec_from_cfg(cfg_for(tmp_path, "controller=ddpg"))
    assert ev.study == mc.study and ev.directory == mc.directory and ev.study.startswith("ddpg-paper-")
    other = spec_from_cfg(cfg_for(tmp_path, "controller=ddpg", "controller.label=mine"))
    assert other.study.startswith("mine-paper-") and other.directory != mc.directory


def test_a_complete_stored_study_is_reused_and_says_so(tmp_path, caplog):
    """An identical rerun reuses the complete study (keyed by content hash) with a line
    saying so, and --rerun (mc.rerun=true) recomputes it."""
    import logging

    from fipwc_cli.results.catalog import find_study, list_studies

    caplog.set_level(logging.INFO, logger="fipwc")
    d = run_study(cfg_for(tmp_path))
    stamp = (d / "results.parquet").stat().st_mtime_ns
    assert run_study(cfg_for(tmp_path)) == d
    assert (d / "results.parquet").stat().st_mtime_ns == stamp  # not rewritten
    assert any(r.getMessage().startswith(f"Reusing the stored study {d.name} (25 runs, complete)")
               for r in caplog.records)
    run_study(cfg_for(tmp_path, "mc.rerun=true"))
    assert (d / "results.parquet").stat().st_mtime_ns != stamp
    (s,) = list_studies(tmp_path / "studies")
    assert (s.study, s.controller, s.scenario, s.runs, s.complete) == (d.name, "pd", "paper", 25, True)
    assert s.mean == pytest.approx(store.read_results(d)["reward"].mean())
    assert find_study(tmp_path / "studies", d.name[:9]).directory == d  # a unique prefix is enough
    with pytest.raises(store.StudyError, match=r"no study 'nope' in .*; `fipwc studies` lists the stored ones"):
        find_study(tmp_path / "studies", "nope")
    # mc.bootstrap changes only the CI, not the identity: a reuse with another count redoes the summary alone
    before = json.loads((d / "_summary.json").read_text())
    assert before["bootstrap_resamples"] == 200
    stamp = (d / "results.parquet").stat().st_mtime_ns
    assert run_study(cfg_for(tmp_path, "mc.bootstrap=50")) == d
    after = json.loads((d / "_summary.json").read_text())
    assert after["bootstrap_resamples"] == 50 and after["reward"]["mean"] == before["reward"]["mean"]
    assert after["reward"]["ci95_low"] != before["reward"]["ci95_low"]
    assert (d / "results.parquet").stat().st_mtime_ns == stamp
    assert any("its summary was recomputed with mc.bootstrap=50" in r.getMessage() for r in caplog.records)


def test_an_unfinished_study_run_again_says_resume_would_continue_it(tmp_path, caplog):
    import logging

    d = run_study(cfg_for(tmp_path))
    (d / "results.parquet").unlink()
    caplog.set_level(logging.INFO, logger="fipwc")
    run_study(cfg_for(tmp_path))
    assert any("3 chunk(s) stored from an unfinished run; starting over (--resume would continue from them)"
               in r.getMessage() for r in caplog.records)


def test_a_label_never_splits_one_study_in_two(tmp_path):
    """`controller.label=X` on a stored study's identity uses that study (no recompute, no second
    copy); mc.reuse_any_label=false (what compare sets, whose rows are its labels) keeps the labels apart."""
    d = run_study(cfg_for(tmp_path))
    stamp = (d / "results.parquet").stat().st_mtime_ns
    again = spec_from_cfg(cfg_for(tmp_path, "controller.label=mine"))
    assert again.directory == d and again.controller == "pd"
    assert run_study(cfg_for(tmp_path, "controller.label=mine")) == d
    assert (d / "results.parquet").stat().st_mtime_ns == stamp
    assert [p.name for p in (tmp_path / "studies").iterdir()] == [d.name]
    apart = spec_from_cfg(cfg_for(tmp_path, "controller.label=mine", "mc.reuse_any_label=false"))
    assert apart.study.startswith("mine-paper-") and apart.directory != d
