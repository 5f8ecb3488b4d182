"""Fault injection on studies: kills at chosen moments, resumes with another chunk size, damaged and
foreign files, garbage metadata, two writers. Every survivor must equal the uninterrupted study bit for bit;
every failure must be one line naming the file. Tiny studies (20 runs of 0.2 s) keep the module cheap.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import subprocess
import sys
import time

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from fipwc_cli.errors import StudyError, UserError
from fipwc_cli.montecarlo import run_study, spec_from_cfg
from fipwc_cli.results import atomic, lock, manifest, resume, store
from fipwc_cli.results.catalog import find_study, list_studies, load_identities
from fipwc_cli.results.code_version import code_version
from fipwc_cli.validate import compose
from tests.conftest import REPO

RUNS = 20


class Killed(BaseException):
    """Stands for a SIGKILL at a chosen moment (a BaseException, so nothing catches it on the way up)."""


def cfg_for(root, *extra):
    return compose([f"mc.studies_dir={root / 'studies'}", f"mc.runs={RUNS}", "mc.chunk_size=5", "sim.duration=0.2",
                    "mc.progress=false", "mc.bootstrap=10", *extra])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref")
    return store.read_results(run_study(cfg_for(root)))


def _kill_after_parts(monkeypatch, n: int, between_part_and_manifest: bool = False):
    """Make the n-th part written 'kill' the run: after its manifest entry, or between its rename and it."""
    real = resume.write_part
    count = {"n": 0}

    def write(d, c, runs, df, spec):
        entry = real(d, c, runs, df, spec)
        count["n"] += 1
        if count["n"] == n and between_part_and_manifest:
            raise Killed
        return entry

    real_save = manifest.save

    def save(d, m):
        real_save(d, m)
        if count["n"] >= n:
            raise Killed

    monkeypatch.setattr(resume, "write_part", write)
    monkeypatch.setattr(manifest, "save", save)


def _killed_study(tmp_path, monkeypatch, n=2, between=False, *extra):
    with monkeypatch.context() as mp:
        _kill_after_parts(mp, n, between)
        with pytest.raises(Killed):
            run_study(cfg_for(tmp_path, *extra))
    return spec_from_cfg(cfg_for(tmp_path)).directory


def flip_silently(path) -> None:
    """Flip one bit of ``path`` where the file still parses, with changed numbers (the silent case)."""
    raw = path.read_bytes()
    before = pq.read_table(path)
    for i in range(4, len(raw)):
        b = bytearray(raw)
        b[i] ^= 0x01
        path.write_bytes(bytes(b))
        try:
            t = pq.read_table(path)
        except Exception:
            continue
        if t.schema.equals(before.schema) and not t.equals(before):
            return
    raise AssertionError("no silent flip found")


def _messages(caplog) -> str:
    return "\n".join(r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("chunk", [2, 5, 7, 50])
@pytest.mark.parametrize("between", [False, True])
def test_s1_resume_with_another_chunk_size_is_bit_identical(tmp_path, monkeypatch, caplog, reference, chunk, between):
    caplog.set_level(logging.INFO, logger="fipwc")
    d = _killed_study(tmp_path, monkeypatch, 2, between)
    assert not (d / store.RESULTS).exists()
    got = store.read_results(run_study(cfg_for(tmp_path, "mc.resume=true", f"mc.chunk_size={chunk}")))
    pd.testing.assert_frame_equal(got, reference, check_exact=True)
    if chunk != 5:
        assert "was started with mc.chunk_size=5" in _messages(caplog)
    if between:  # the part renamed just before the kill is not in the manifest: recomputed, and said so
        assert "not in its manifest" in _messages(caplog)
    m = manifest.load(d)
    assert m["chunk_size"] == 5 and len(m["parts"]) == 4 and m["results"]["rows"] == RUNS
    # a later plain run reuses it (verified), and says so
    caplog.clear()
    run_study(cfg_for(tmp_path))
    assert "Reusing the stored study" in _messages(caplog)


def test_s2_flipped_byte_in_a_part_is_recomputed_on_resume(tmp_path, monkeypatch, caplog, reference):
    caplog.set_level(logging.INFO, logger="fipwc")
    d = _killed_study(tmp_path, monkeypatch, 3)
    flip_silently(store.part_path(d, 1))
    got = store.read_results(run_study(cfg_for(tmp_path, "mc.resume=true")))
    pd.testing.assert_frame_equal(got, reference, check_exact=True)
    assert "part-00001.parquet.part does not match the study's _manifest.json (damaged or replaced); recomputing" \
        in _messages(caplog)


def test_s2_foreign_part_copied_in_is_never_used(tmp_path, monkeypatch, caplog, reference):
    caplog.set_level(logging.INFO, logger="fipwc")
    other = store.read_results(run_study(cfg_for(tmp_path / "other", "controller=zero")))
    assert not other["reward"].equals(reference["reward"])
    foreign = store.part_path(spec_from_cfg(cfg_for(tmp_path / "other", "controller=zero")).directory, 2)
    d = _killed_study(tmp_path, monkeypatch, 2)
    shutil.copyfile(foreign, store.part_path(d, 2))  # not listed: recomputed
    shutil.copyfile(foreign, store.part_path(d, 0))  # listed with another checksum: recomputed
    got = store.read_results(run_study(cfg_for(tmp_path, "mc.resume=true")))
    pd.testing.assert_frame_equal(got, reference, check_exact=True)
    assert "part-00000.parquet.part does not match" in _messages(caplog)
    meta = pq.read_schema(store.part_path(d, 2)).metadata
    assert meta[manifest.META_STUDY] == d.name.encode() and meta[manifest.META_FIRST] == b"10"


def test_s2_damaged_results_is_not_reused_but_rebuilt(tmp_path, caplog, reference):
    caplog.set_level(logging.INFO, logger="fipwc")
    d = run_study(cfg_for(tmp_path))
    f = d / store.RESULTS
    flip_silently(f)
    with pytest.raises(StudyError, match=r"results.parquet.*does not match the study's _manifest.json"):
        store.read_results(d)
    from fipwc_cli.commands.studies import show_command

    with pytest.raises(StudyError, match=r"results\.parquet"):
        show_command(tmp_path / "studies", d.name)
    run_study(cfg_for(tmp_path))
    assert "is not used: the SHA-256 of results.parquet does not match" in _messages(caplog)
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_s2_damaged_summary_is_recomputed_on_reuse_and_refused_by_show(tmp_path, caplog):
    from fipwc_cli.commands.studies import show_command

    caplog.set_level(logging.INFO, logger="fipwc")
    d = run_study(cfg_for(tmp_path))
    good = (d / store.SUMMARY_JSON).read_text()
    s = json.loads(good)
    s["reward"]["mean"] = 1.0
    (d / store.SUMMARY_JSON).write_text(json.dumps(s))
    with pytest.raises(StudyError, match=r"_summary\.json.*does not match"):
        show_command(tmp_path / "studies", d.name)
    run_study(cfg_for(tmp_path))
    assert "its summary was recomputed" in _messages(caplog)
    assert (d / store.SUMMARY_JSON).read_text() == good


def _report_of(tmp_path, d):
    rep = tmp_path / "report" / "studies" / d.name
    rep.mkdir(parents=True)
    for f in store.STUDY_FILES:
        shutil.copyfile(d / f, rep / f)
    return tmp_path / "report", rep


def test_compare_from_refuses_short_string_typed_or_unverifiable_studies(tmp_path):
    from fipwc_cli.report.render import load_results

    d = run_study(cfg_for(tmp_path))
    src, rep = _report_of(tmp_path, d)
    assert len(load_results(src, False)[0]) == RUNS
    df = store.read_results(rep)
    # 10 rows of a 20-run study, with a manifest made to match (what a bug or a hand edit would leave)
    store.write_table(rep / store.RESULTS, df.head(10), {manifest.META_STUDY: rep.name.encode()})
    m = manifest.load(rep)
    m["results"] = manifest.entry(rep / store.RESULTS, 10)
    manifest.save(rep, m)
    with pytest.raises(StudyError, match=r"holds 10 rows but its study has runs=20"):
        load_results(src, False)
    store.write_table(rep / store.RESULTS, df.head(10))  # no study id in its metadata
    m["results"] = manifest.entry(rep / store.RESULTS, 10)
    manifest.save(rep, m)
    with pytest.raises(StudyError, match=r"results\.parquet records no study id in its Parquet metadata"):
        load_results(src, False)
    # string-typed columns
    t = pa.Table.from_pandas(df.astype({"reward": str}), preserve_index=False)
    pq.write_table(t, rep / store.RESULTS)
    with pytest.raises(StudyError, match=r"results.parquet has column\(s\) of the wrong type: reward"):
        load_results(src, False)
    # no manifest
    shutil.copyfile(d / store.RESULTS, rep / store.RESULTS)
    (rep / manifest.MANIFEST).unlink()
    with pytest.raises(StudyError, match=r"has no _manifest\.json"):
        load_results(src, False)
    (rep / manifest.MANIFEST).write_text("{garbage")
    with pytest.raises(StudyError, match=r"_manifest\.json is not a valid fipwc study manifest"):
        load_results(src, False)


def test_readers_survive_garbage_identity_and_summary(tmp_path):
    from fipwc_cli.commands.studies import list_command, show_command

    a = run_study(cfg_for(tmp_path))
    b = run_study(cfg_for(tmp_path, "controller=zero"))
    (a / store.IDENTITY).write_text("\x00garbage")
    (b / store.SUMMARY_JSON).write_text("[1, 2]")
    found = {s.study: s for s in list_studies(tmp_path / "studies")}
    assert "_identity.json is not a valid study identity" in found[a.name].problem
    assert "_summary.json is not a valid study summary" in found[b.name].problem
    assert list_command(tmp_path / "studies") == 2
    for d in (a, b):
        with pytest.raises(StudyError, match=re.escape(str(d))):
            show_command(tmp_path / "studies", d.name)
    with pytest.raises(StudyError, match=r"_identity\.json is not a valid study identity"):
        load_identities({a.name: a})
    assert find_study(tmp_path / "studies", b.name).problem


def test_completion_checks_every_run_once(tmp_path, monkeypatch):
    """A part whose rows are not its run range (a forged manifest entry) stops the study with one line."""
    d = _killed_study(tmp_path, monkeypatch, 2)
    df = store.read_part(store.part_path(d, 0))
    store.write_table(store.part_path(d, 1), df,
                      resume.part_meta(spec_from_cfg(cfg_for(tmp_path)), df["run"].to_numpy()))
    m = manifest.load(d)
    m["parts"]["part-00001.parquet.part"] = manifest.entry(store.part_path(d, 1), 5, first=5, stop=10,
                                                           code=code_version())  # forged by this code
    manifest.save(d, m)
    with pytest.raises(StudyError, match=r"part-00001.parquet.part holds 5 rows that are not runs 5..9"):
        run_study(cfg_for(tmp_path, "mc.resume=true"))


HOLD = """
import sys, time
from pathlib import Path
from fipwc_cli.results import lock
with lock.exclusive(Path(sys.argv[1]), "Study"):
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _holder(d, seconds):
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d), str(seconds)], cwd=REPO, stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_second_writer_waits_for_the_first_and_names_its_pid(tmp_path, caplog, reference):
    caplog.set_level(logging.INFO, logger="fipwc")
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    p = _holder(d, 3.0)  # long enough that the study below meets it on a loaded machine
    with pytest.raises(UserError, match=rf"is being written by process {p.pid}; wait for it"):
        with lock.exclusive(d, "Study", wait=False):
            pass
    t0 = time.monotonic()
    got = store.read_results(run_study(cfg_for(tmp_path)))
    assert time.monotonic() - t0 > 0.3 and p.wait(10) == 0
    assert f"is being written by process {p.pid}; waiting" in _messages(caplog)
    pd.testing.assert_frame_equal(got, reference, check_exact=True)


def test_a_killed_writer_leaves_no_stale_lock(tmp_path):
    d = tmp_path / "s"
    p = _holder(d, 60)
    p.kill()
    p.wait()
    with lock.exclusive(d, "Study", wait=False):
        assert (d / lock.LOCK).read_text().strip() == str(os.getpid())


def test_atomic_writes_fsync_the_file_and_the_folder(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.readlink(f"/proc/self/fd/{fd}")), real(fd)))
    atomic.write_text(tmp_path / "a.txt", "x")
    assert any(".a.txt.tmp-" in s for s in synced) and str(tmp_path) in synced
    synced.clear()

    def two(p):
        (p / "model.zip").write_text("m")
        (p / "buffer.pkl").write_text("b")

    atomic.atomic_dir(tmp_path / "ckpt", two)
    atomic.atomic_dir(tmp_path / "ckpt", two)  # replaces an existing folder
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["buffer.pkl", "model.zip"]
    assert sum("model.zip" in s for s in synced) == 2 and not list(tmp_path.glob(".*"))
