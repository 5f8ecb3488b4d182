"""One study computed in shards (fipwc_cli/study_shards.py) is the one-process study, bit for bit.

* Shards computed in any order, by separate processes, give the one-process study's results.parquet rows exactly;
  the last shard to finish assembles the study, the others leave it incomplete (no results.parquet).
* A shard killed mid-way and run again keeps its verified parts and computes the rest: the same study.
* A damaged part of a shard is never merged: it is recomputed by a rerun of its shard (or by the assembling
  --resume), and the study is the same.
* Two processes never run the same shard at once (its lease); a sharded study's chunk size is the first shard's.
* Bad shard settings: one line, exit 2 (in process), nothing written.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from fipwc_cli import study_shards
from fipwc_cli.errors import ConfigError, UserError
from fipwc_cli.montecarlo import run_study, spec_from_cfg
from fipwc_cli.results import lease, manifest, store
from fipwc_cli.validate import compose
from tests.conftest import REPO

RUNS, CHUNK = 30, 5


def cfg_for(root, *extra):
    return compose([f"mc.studies_dir={root / 'studies'}", f"mc.runs={RUNS}", f"mc.chunk_size={CHUNK}",
                    "sim.duration=0.2", "mc.progress=false", "mc.bootstrap=10", *extra])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref")
    return store.read_results(run_study(cfg_for(root)))


def _shard(root, i, n=3, *extra):
    return run_study(cfg_for(root, f"mc.shards={n}", f"mc.shard={i}", *extra))


def test_shards_in_any_order_assemble_the_one_process_study(tmp_path, reference):
    d = _shard(tmp_path, 2)
    assert not (d / store.RESULTS).exists()  # one shard of three: the study is not complete
    assert d == spec_from_cfg(cfg_for(tmp_path)).directory  # the sharding is not part of the identity
    _shard(tmp_path, 0)
    assert not (d / store.RESULTS).exists()
    _shard(tmp_path, 1)  # the last one assembles it
    got = store.read_results(d)
    pd.testing.assert_frame_equal(got, reference, check_exact=True)
    m = manifest.load(d)
    assert sorted(m["parts"]) == [store.part_path(d, c).name for c in range(RUNS // CHUNK)]
    assert all(e["cpu_s"] >= 0 for e in m["parts"].values())
    summ = json.loads((d / store.SUMMARY_JSON).read_text())
    assert summ["compute"]["parts_timed"] == RUNS // CHUNK and summ["compute"]["cpu_s"] > 0
    # Each shard wrote only its own chunks (c mod 3 = shard) in its own manifest.
    for i in range(3):
        sm = json.loads(study_shards.shard_file(d, i, 3).read_text())
        assert sorted(sm["parts"]) == [store.part_path(d, c).name for c in range(RUNS // CHUNK) if c % 3 == i]


def test_separate_processes_compute_the_shards_and_the_last_assembles(tmp_path, reference):
    code = ("import sys; from fipwc_cli.montecarlo import run_study; from tests.test_shards import cfg_for; "
            "from pathlib import Path; run_study(cfg_for(Path(sys.argv[1]), 'mc.shards=2', f'mc.shard={sys.argv[2]}'))")
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path), str(i)], cwd=REPO, env=env)
             for i in range(2)]
    assert [p.wait(300) for p in procs] == [0, 0]
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_a_killed_shard_rerun_keeps_its_verified_parts_and_gives_the_same_study(tmp_path, reference, monkeypatch):
    from fipwc_cli import study_shards as S

    real, calls = S.write_chunk, {"n": 0}

    def dies_after_one(*a, **k):
        if calls["n"] == 1:
            raise KeyboardInterrupt  # a kill after the shard's first part
        calls["n"] += 1
        return real(*a, **k)

    monkeypatch.setattr(S, "write_chunk", dies_after_one)
    with pytest.raises(KeyboardInterrupt):
        _shard(tmp_path, 0, 2)
    monkeypatch.setattr(S, "write_chunk", real)
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    sm = json.loads(study_shards.shard_file(d, 0, 2).read_text())
    assert list(sm["parts"]) == [store.part_path(d, 0).name]  # what it finished is recorded, the rest not
    assert not (d / "_shards" / f"shard-0000{lease.SUFFIX}").exists()  # the lease went with the process's stack
    counted = {"n": 0}

    def counting(*a, **k):
        counted["n"] += 1
        return real(*a, **k)

    monkeypatch.setattr(S, "write_chunk", counting)
    _shard(tmp_path, 0, 2)
    assert counted["n"] == 2  # chunks 2 and 4: chunk 0 was kept
    _shard(tmp_path, 1, 2)
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_a_damaged_shard_part_is_never_merged(tmp_path, reference, caplog):
    import logging

    caplog.set_level(logging.INFO, logger="fipwc")
    _shard(tmp_path, 0, 2)
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    p = store.part_path(d, 2)  # shard 0's
    raw = bytearray(p.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    p.write_bytes(bytes(raw))
    _shard(tmp_path, 1, 2)  # the last shard: it finds shard 0's damaged part and does not assemble
    assert not (d / store.RESULTS).exists()
    assert "does not match" in caplog.text and "chunks" in caplog.text
    _shard(tmp_path, 0, 2)  # shard 0 again: its damaged part is recomputed, and the study assembled
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_the_assembling_resume_computes_what_no_shard_has(tmp_path, reference):
    _shard(tmp_path, 1, 3)
    d = run_study(cfg_for(tmp_path, "mc.resume=true"))  # no mc.shard: computes shards 0 and 2's chunks
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)
    assert not list((d / "_shards").glob(f"*{lease.SUFFIX}"))


def test_a_later_shard_takes_the_studys_chunk_size(tmp_path, reference):
    _shard(tmp_path, 0, 2)
    d = _shard(tmp_path, 1, 2, "mc.chunk_size=7")  # the study was started with 5: 7 would break the chunking
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)
    assert manifest.load(d)["chunk_size"] == CHUNK


def test_the_same_shard_twice_at_once_is_refused_in_one_line(tmp_path):
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    held = lease.acquire(d / "_shards" / "shard-0001", "test")
    try:
        with pytest.raises(UserError, match=r"is being written by process \d+ on host .*; wait for it"):
            _shard(tmp_path, 1, 2)
    finally:
        held.release()
    assert not list(store.part_files(d))  # nothing computed by the refused shard


def test_a_one_process_run_refuses_while_a_shard_runs(tmp_path):
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    held = lease.acquire(d / "_shards" / "shard-0000", "test")
    try:
        with pytest.raises(UserError, match="has shards running"):
            run_study(cfg_for(tmp_path))
    finally:
        held.release()


@pytest.mark.parametrize("extra, match", [
    (["mc.shards=0"], "mc.shards must be a positive integer, got 0"),
    (["mc.shards=2", "mc.shard=2"], r"mc.shard must be null or an integer in 0..1 \(mc.shards=2\), got 2"),
    (["mc.shards=2", "mc.shard=-1"], "got -1"),
    (["mc.shards=2", "mc.shard=0", "mc.rerun=true"], "mc.rerun=true cannot be combined with mc.shard"),
    (["mc.shards=2", "mc.shard=0", "mc.backend=ray"], "mc.backend must be local"),
    (["mc.backend=spark"], "mc.backend must be one of local, ray, got 'spark'"),
])
def test_bad_shard_settings_are_one_line_and_write_nothing(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match) as e:
        run_study(cfg_for(tmp_path, *extra))
    assert "\n" not in str(e.value)
    assert not (tmp_path / "studies").exists()


def test_bad_shard_settings_on_the_cli_exit_2(in_process, tmp_path):
    code, _out, err = in_process("mc", "--runs", "10", "mc.shards=2", "mc.shard=5", f"out_dir={tmp_path / 'o'}")
    assert code == 2 and "mc.shard must be null or an integer in 0..1" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


KILLABLE = """
import sys, time
from pathlib import Path
from fipwc_cli import study_shards as S
from fipwc_cli.montecarlo import run_study
from tests.test_shards import cfg_for
real = S.write_chunk
def slow(*a, **k):
    out = real(*a, **k)
    print("part", flush=True)
    time.sleep(60)  # killed here, after its first part, holding its lease
    return out
S.write_chunk = slow
run_study(cfg_for(Path(sys.argv[1]), "mc.shards=2", "mc.shard=0"))
"""


def test_a_sigkilled_shard_process_is_redone_by_running_it_again(tmp_path, reference):
    import signal

    p = subprocess.Popen([sys.executable, "-c", KILLABLE, str(tmp_path)], cwd=REPO, stdout=subprocess.PIPE,
                         text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert p.stdout.readline().strip() == "part"
    p.send_signal(signal.SIGKILL)
    p.wait()
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    assert (d / "_shards" / f"shard-0000{lease.SUFFIX}").is_dir()  # a dead holder's lease is left behind
    _shard(tmp_path, 0, 2)  # taken over at once (its holder's pid is gone on this host), the rest computed
    _shard(tmp_path, 1, 2)
    pd.testing.assert_frame_equal(store.read_results(d), reference, check_exact=True)


def test_fipwc_studies_shows_an_unfinished_sharded_studys_progress(tmp_path, in_process):
    _shard(tmp_path, 0, 3)  # chunks 0 and 3 of 6: 10 of 30 runs
    d = spec_from_cfg(cfg_for(tmp_path)).directory
    held = lease.acquire(d / "_shards" / "shard-0001", "test")
    try:
        code, out, _err = in_process("studies", "--studies-dir", str(tmp_path / "studies"))
        assert code == 0 and "unfinished: 10/30 runs, 1 shard(s)" in " ".join(out.split())
        code, _out, err = in_process("studies", "show", d.name, "--studies-dir", str(tmp_path / "studies"))
        assert code == 2 and "unfinished: 10/30 runs" in err and "shard-0001 (process" in err
        assert "the last one to finish assembles it" in err
    finally:
        held.release()
