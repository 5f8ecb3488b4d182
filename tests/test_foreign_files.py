"""Another study's files copied into a study folder are never read as its numbers.

Before: with another study's results.parquet and _manifest.json copied in, `fipwc mc` (and `--resume`) said
"Reusing the stored study ... (complete)" with the other study's numbers (and recomputed the summary from them),
`compare --from` wrote them into table1.csv, and with the summaries copied too `fipwc studies show` agreed:
every check compared the files with the manifest found beside them, none with the folder's study id. Now the
folder's name, the hash of its _identity.json, the manifest's ``study`` and the study id in every Parquet
file's metadata must agree: the writer rebuilds the study (recomputing what is not its own), a reader refuses it
in one line naming the file. Each reader runs in this process (real Hydra, `tests/conftest.in_process`).
"""

from __future__ import annotations

import csv
import json
import shutil

import pandas as pd
import pytest

from fipwc_cli.montecarlo import run_study
from fipwc_cli.results import manifest, resume, store
from fipwc_cli.validate import compose

OPTS = ["sim.duration=0.3", "mc.bootstrap=10"]
ARGS = ("--runs", "6", "--chunk-size", "3", "--no-progress", *OPTS)
COMBOS = {
    "results+manifest": [store.RESULTS, manifest.MANIFEST],
    "+summaries": [store.RESULTS, manifest.MANIFEST, store.SUMMARY_JSON, store.SUMMARY_MD],
    "+parts": [store.RESULTS, manifest.MANIFEST, store.SUMMARY_JSON, store.SUMMARY_MD, store.PARTS],
    "only parts": [store.PARTS],
}


def _study(root, *extra):
    cfg = compose([f"mc.studies_dir={root / 'studies'}", "mc.runs=6", "mc.chunk_size=3", "mc.progress=false",
                   *OPTS, *extra])
    return run_study(cfg)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """Study X (seed 0) and study Y (seed 1), each in its own --out folder, with X's numbers."""
    root = tmp_path_factory.mktemp("foreign")
    x, y = _study(root / "X"), _study(root / "Y", "seed=1")
    assert x.name != y.name and x.name.rsplit("-", 1)[0] == y.name.rsplit("-", 1)[0]  # same label and scenario
    mean = lambda d: json.loads((d / store.SUMMARY_JSON).read_text())["reward"]["mean"]  # noqa: E731
    assert f"{mean(x):,.2f}" != f"{mean(y):,.2f}"  # what a reader shows tells them apart
    return x, y, store.read_results(x), mean(x), mean(y)


def _tampered(tmp_path, pristine, combo):
    """A copy of X's --out folder with Y's files of ``combo`` copied over X's."""
    x, y, *_ = pristine
    out = tmp_path / "X"
    shutil.copytree(x.parents[1], out)
    d = out / "studies" / x.name
    for name in COMBOS[combo]:
        if name == store.PARTS:
            for f in (y / store.PARTS).iterdir():
                shutil.copyfile(f, d / store.PARTS / f.name)
        else:
            shutil.copyfile(y / name, d / name)
    return out, d


def _error_line(err: str) -> str:
    (line,) = [ln for ln in err.splitlines() if ln.strip()]
    assert line.startswith("Error: ")
    return line


@pytest.mark.parametrize("combo", list(COMBOS))
@pytest.mark.parametrize("resume_flag", [(), ("--resume",)], ids=["mc", "mc --resume"])
def test_mc_rebuilds_a_study_with_foreign_files(tmp_path, in_process, pristine, combo, resume_flag):
    _, _, ref, x_mean, _ = pristine
    out, d = _tampered(tmp_path, pristine, combo)
    code, stdout, err = in_process("mc", *ARGS, "--out", str(out), *resume_flag)
    assert code == 0, err
    assert "Reusing the stored study" not in stdout
    assert f"is not used: {d}" in stdout  # the foreign file is named
    pd.testing.assert_frame_equal(store.read_results(d), ref, check_exact=True)
    assert json.loads((d / store.SUMMARY_JSON).read_text())["reward"]["mean"] == x_mean
    assert all(store.written_by(p) == d.name.encode() for p in store.part_files(d))
    assert store.study_id_problem(d, parts=True, summary=True) is None


@pytest.mark.parametrize("combo", list(COMBOS))
def test_compare_from_refuses_a_study_with_foreign_files(tmp_path, in_process, pristine, combo):
    _, y, _, x_mean, _ = pristine
    out, d = _tampered(tmp_path, pristine, combo)
    code, _, err = in_process("compare", "--from", str(out), "--out", str(tmp_path / "report"),
                              "compare.figures=false", "mc.bootstrap=10")
    tables = list((tmp_path / "report").rglob("table1.csv"))
    if combo == "only parts":  # results.parquet and its manifest are X's own: X's numbers (parts are not read)
        assert code == 0, err
        (row,) = csv.DictReader(tables[0].open())
        assert float(row["Average"]) == pytest.approx(x_mean, rel=1e-12)
        return
    assert code == 2 and not tables
    assert f"{d / manifest.MANIFEST} belongs to study {y.name}, not {d.name}" in _error_line(err)


@pytest.mark.parametrize("combo", list(COMBOS))
def test_studies_show_refuses_a_study_with_foreign_files(tmp_path, in_process, pristine, combo):
    _, y, _, x_mean, y_mean = pristine
    out, d = _tampered(tmp_path, pristine, combo)
    code, stdout, err = in_process("studies", "show", d.name, "--studies-dir", str(out / "studies"))
    assert f"{y_mean:,.2f}" not in stdout
    if combo == "only parts":
        assert code == 0, err
        assert f"{x_mean:,.2f}" in stdout
        return
    assert code == 2
    assert f"{d / manifest.MANIFEST} belongs to study {y.name}" in _error_line(err)
    code, stdout, _ = in_process("studies", "--studies-dir", str(out / "studies"))
    assert code == 0 and "damaged" in stdout and f"{y_mean:,.2f}" not in stdout


def _resign(d, name):
    """Record ``name``'s current checksum in the manifest (a forged manifest: the checksums then all match)."""
    m = manifest.load(d)
    if name == store.RESULTS:
        m["results"] = manifest.entry(d / name, m["results"]["rows"])
    elif name.startswith(store.PARTS):
        part = d / name
        m["parts"][part.name] = manifest.entry(part, **{k: m["parts"][part.name][k] for k in ("rows", "first",
                                                                                              "stop")})
    else:
        manifest.record_file(d, m, name)
    manifest.save(d, m)


@pytest.mark.parametrize("name, why", [
    (store.RESULTS, "results.parquet was written by another study ({y})"),
    (store.SUMMARY_JSON, "_summary.json is the summary of study {y}"),
    (f"{store.PARTS}/part-00001.parquet.part", "part-00001.parquet.part was written by another study ({y})"),
])
def test_a_foreign_file_behind_a_forged_manifest_is_still_named(tmp_path, pristine, name, why):
    """The manifest's checksums made to match a foreign file: the file's own study id still gives it away."""
    x, y, ref, *_ = pristine
    d = tmp_path / "studies" / x.name
    shutil.copytree(x, d)
    shutil.copyfile(y / name, d / name)
    _resign(d, name)
    problem = store.study_id_problem(d, parts=True, summary=True)
    assert problem and why.format(y=y.name) in problem
    state, reason = resume.stored_state(d, json.loads((d / store.IDENTITY).read_text()))
    if name == store.SUMMARY_JSON:  # the writer recomputes a summary from its verified results on reuse
        assert state is not None
    else:
        assert state is None and why.format(y=y.name) in reason
    rebuilt = _study(tmp_path)
    assert rebuilt == d
    pd.testing.assert_frame_equal(store.read_results(d), ref, check_exact=True)
    assert json.loads((d / store.SUMMARY_JSON).read_text())["study"] == d.name  # what `fipwc mc` prints
    assert store.study_id_problem(d, parts=True, summary=True) is None


def test_an_identity_that_is_not_the_folders_is_refused(tmp_path, pristine):
    x, y, *_ = pristine
    d = tmp_path / "studies" / x.name
    shutil.copytree(x, d)
    shutil.copyfile(y / store.IDENTITY, d / store.IDENTITY)
    with pytest.raises(store.StudyError, match=rf"_identity\.json is not the identity of study {x.name}"):
        store.read_results(d)
