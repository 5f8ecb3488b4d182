"""A study's numbers are never those of other code (fipwc_cli/results/code_version.py).

The study's folder is keyed by its configuration only. Each part therefore records the code that computed it, and a
stored study, a resumed one or a shard's parts computed by other code (an older fipwc, or another machine's install)
are recomputed instead of reused or merged. "Other code" is simulated by running under a patched version string.
"""

from __future__ import annotations

import logging
import shutil

import pandas as pd
import pytest

from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import code_version as cv
from fipwc_cli.results import manifest, resume, store
from tests.test_shards import cfg_for

OTHER = "0" * 64  # the version string of "other code"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return store.read_results(run_study(cfg_for(tmp_path_factory.mktemp("ref"))))


def _under_other_code(monkeypatch, *args):
    with monkeypatch.context() as mp:
        mp.setattr(resume, "code_version", lambda: OTHER)
        return run_study(cfg_for(*args))


def test_parts_record_the_code_that_computed_them(tmp_path):
    m = manifest.load(run_study(cfg_for(tmp_path)))
    assert {e["code"] for e in m["parts"].values()} == {cv.code_version()}
    assert len(cv.code_version()) == 64


def test_a_stored_study_of_other_code_is_recomputed_not_reused(tmp_path, monkeypatch, caplog, reference):
    d = _under_other_code(monkeypatch, tmp_path)
    caplog.set_level(logging.INFO, logger="fipwc")
    assert run_study(cfg_for(tmp_path)) == d
    assert "of its parts were computed by other fipwc code than this" in caplog.text
    assert "Reusing the stored study" not in caplog.text
    assert {e["code"] for e in manifest.load(d)["parts"].values()} == {cv.code_version()}
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_a_resumed_study_never_merges_parts_of_other_code(tmp_path, monkeypatch, caplog, reference):
    d = _under_other_code(monkeypatch, tmp_path)
    (d / store.RESULTS).unlink()  # as if the other code's run had stopped before assembling
    caplog.set_level(logging.INFO, logger="fipwc")
    run_study(cfg_for(tmp_path, "mc.resume=true"))
    assert "was computed by other fipwc code than this" in caplog.text
    assert {e["code"] for e in manifest.load(d)["parts"].values()} == {cv.code_version()}
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_shards_on_installs_that_differ_are_not_assembled_into_one_study(tmp_path, monkeypatch, caplog, reference):
    _under_other_code(monkeypatch, tmp_path, "mc.shards=2", "mc.shard=0")
    caplog.set_level(logging.INFO, logger="fipwc")
    d = run_study(cfg_for(tmp_path, "mc.shards=2", "mc.shard=1"))
    assert not (d / store.RESULTS).exists()  # shard 0's parts are not this code's: the study is not complete
    assert "was computed by other fipwc code than this" in caplog.text
    run_study(cfg_for(tmp_path, "mc.shards=2", "mc.shard=0"))  # shard 0 again, on this code: it completes
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_the_version_follows_the_counted_sources_only(tmp_path, monkeypatch):
    pkg = tmp_path / "fipwc_cli"
    shutil.copytree(cv.PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so", "policies"))
    monkeypatch.setattr(cv, "PACKAGE", pkg)

    def version():
        cv.code_version.cache_clear()
        return cv.code_version()

    try:
        base = version()
        assert base == cv.code_version()  # cached
        (pkg / "report" / "tables.py").write_text((pkg / "report" / "tables.py").read_text() + "\n# presentation\n")
        (pkg / "cli.py").write_text((pkg / "cli.py").read_text() + "\n")
        assert version() == base
        (pkg / "transition.py").write_text((pkg / "transition.py").read_text() + "\n# any change\n")
        assert version() != base
    finally:
        cv.code_version.cache_clear()


def test_a_ray_worker_on_another_install_refuses_its_chunk(tmp_path):
    """The driver writes and stamps the parts of a Ray study, so each task checks the driver's version first."""
    from omegaconf import OmegaConf

    from fipwc_cli.errors import StudyError
    from fipwc_cli.montecarlo import spec_from_cfg
    from fipwc_cli.study_chunks import remote_chunk

    cfg = cfg_for(tmp_path)
    spec, yaml = spec_from_cfg(cfg), OmegaConf.to_yaml(cfg)
    with pytest.raises(StudyError, match=r"a Ray worker on host .* runs other fipwc code than the driver \(version "
                                         r"[0-9a-f]{12}, the driver's 000000000000\); install the driver's fipwc"):
        remote_chunk(yaml, spec, 0, 1, OTHER)
    c, df, _ = remote_chunk(yaml, spec, 0, 1, cv.code_version())
    assert c == 0 and len(df) == 5
