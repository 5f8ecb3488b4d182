"""`fipwc compare` end to end: files, numbers recomputed from Parquet, --from byte for byte, mixing guard.

The module's report is made by a real `fipwc compare` process; the other commands run in this process
(``tests/conftest.in_process``: the same entry point, real Hydra, no interpreter start-up), since they test compare's
rules rather than process behaviour."""

import json

import numpy as np
import pandas as pd
import pytest

from fipwc_cli.report.tables import PAPER_TABLE1

ARGS = ["compare", "--runs", "12", "--controllers", "pd,zero", "--no-progress", "sim.duration=0.3",
        "mc.bootstrap=100"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from tests.conftest import run_cli

    cwd = tmp_path_factory.mktemp("cmp")
    r = run_cli(ARGS, cwd)
    assert r.returncode == 0, r.stderr
    (out,) = list((cwd / "outputs" / "compare").glob("*/*"))
    return cwd, out


def test_every_table_and_figure_exists(report):
    _, out = report
    for f in ("table1.md", "table1.csv", "table1.tex", "paired.md", "paired.csv", "README.md", "config.yaml",
              "figures/reward_ecdf.png", "figures/reward_vs_k.png", "figures/ou_disturbances.png"):
        assert (out / f).stat().st_size > 0, f
    for c in ("pd", "zero"):
        for s in ("paper", "no_zdot"):
            for what in ("angles", "force", "motion"):
                assert (out / "figures" / f"{c}-{s}-{what}.png").stat().st_size > 0
    readme = (out / "README.md").read_text()
    assert "figures/pd-no_zdot-angles.png" in readme and "the paper's Fig. 5" in readme
    assert len(list((out / "studies").iterdir())) == 4


def test_every_link_of_the_readme_reaches_a_file(report):
    import re
    from urllib.parse import unquote

    from fipwc_cli.report.render import study_links

    _, out = report
    targets = re.findall(r"\]\(([^)\s]+)\)", (out / "README.md").read_text())
    assert len(targets) > 10
    for t in targets:
        assert (out / unquote(t)).is_file(), t
    # a label with spaces and parentheses (the oracles') still gives whole link targets
    line = study_links("MPC (true plant, oracle)-paper-0123456789ab")
    (summary, results) = re.findall(r"\]\(([^)\s]+)\)", line)
    assert unquote(summary) == "studies/MPC (true plant, oracle)-paper-0123456789ab/_summary.md"
    assert unquote(results).endswith("oracle)-paper-0123456789ab/results.parquet")


def test_table_numbers_equal_those_recomputed_from_parquet(report):
    _, out = report
    t = pd.read_csv(out / "table1.csv")
    assert t["Control System"].tolist()[:2] == ["PD no d_ż", "PD"]  # the paper's row order
    for _, row in t.iterrows():
        (sdir,) = [d for d in (out / "studies").iterdir()
                   if d.name.startswith(f"{row['controller']}-{row['scenario']}-")]
        r = pd.read_parquet(sdir / "results.parquet")["reward"].to_numpy()
        assert row["Average"] == pytest.approx(r.mean(), rel=1e-12)
        assert row["Standard Deviation"] == pytest.approx(r.std(ddof=1), rel=1e-12)
        assert row["Median"] == pytest.approx(np.median(r), rel=1e-12)
        assert row["P5"] == pytest.approx(np.percentile(r, 5), rel=1e-12)
        assert row["Runs"] == 12
        paper = PAPER_TABLE1.get((row["controller"], row["scenario"]))
        if paper:
            assert row["Paper Average"] == paper[0]
        md = (out / "table1.md").read_text()
        assert f"{r.mean():,.2f}" in md
    p = pd.read_csv(out / "paired.csv")
    for _, row in p.iterrows():
        a, b = (pd.read_parquet(next((out / "studies").glob(f"{c}-{row['scenario']}-*")) / "results.parquet")
                .set_index("run")["reward"] for c in (row["A"], row["B"]))
        assert row["mean(A-B)"] == pytest.approx((a - b).mean(), rel=1e-12)
        assert row["share A>B"] == pytest.approx(((a - b) > 0).mean())


def test_representative_trajectories_replay_the_study_runs(report):
    _, out = report
    metas = sorted((out / "trajectories").glob("*.json"))
    assert len(metas) == 4
    for m in metas:
        meta = json.loads(m.read_text())
        r = pd.read_parquet(out / "studies" / meta["study"] / "results.parquet").set_index("run")["reward"]
        assert meta["reward"] == r[meta["run"]]  # the figure's run is the study's run, bit for bit
        assert abs(r[meta["run"]] - r.mean()) == (r - r.mean()).abs().min()


def test_from_reproduces_tables_byte_for_byte(report, in_process, tmp_path):
    _, out = report
    code, _, err = in_process("compare", "--from", str(out), "mc.bootstrap=100")
    assert code == 0, err
    (again,) = list((tmp_path / "outputs" / "compare").glob("*/*"))
    for f in ("table1.md", "table1.csv", "table1.tex", "paired.md", "paired.csv"):
        assert (again / f).read_bytes() == (out / f).read_bytes(), f
    assert (again / "figures" / "pd-paper-motion.png").exists()


def test_second_compare_reuses_the_studies(report, monkeypatch, capsys):
    from tests.conftest import in_process_runner

    cwd, _ = report
    code, out, err = in_process_runner(monkeypatch, capsys)(ARGS, cwd)
    assert code == 0, err
    assert out.count("Reusing the stored study") == 4


def test_compare_refuses_mixed_configs_and_corrupt_parts(report, tmp_path, in_process):
    import shutil

    _, out = report
    from fipwc_cli.montecarlo import run_study
    from fipwc_cli.validate import compose

    mixed = tmp_path / "mixed"
    shutil.copytree(out / "studies", mixed / "studies")
    # A real study with another force limit (an edited _identity.json is refused: it is not the folder's study).
    one = run_study(compose([f"mc.studies_dir={mixed / 'studies'}", "mc.runs=12", "controller=lqr", "sim.F_max=5",
                             "sim.duration=0.3", "mc.bootstrap=100", "mc.progress=false"]))
    assert json.loads((one / "_identity.json").read_text())["sim"]["F_max"] == 5.0
    code, _, err = in_process("compare", "--from", str(mixed))
    assert code != 0 and "differ in ['sim']" in err and "allow_mixed" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = in_process("compare", "--from", str(mixed), "--allow-mixed")
    assert code == 0, err
    (one / "results.parquet").write_bytes(b"garbage")
    code, _, err = in_process("compare", "--from", str(mixed), "--allow-mixed")
    assert code != 0 and "corrupt Parquet file" in err
    code, _, err = in_process("compare", "--from", str(tmp_path / "absent"))
    assert code != 0 and "does not exist" in err


def test_studies_folder_inside_the_report_folder(tmp_path, in_process):
    """One folder per experiment: mc.studies_dir inside hydra.run.dir works, and --from re-renders it."""
    args = ["compare", "--runs", "6", "--controllers", "pd,zero", "--no-progress", "sim.duration=0.2",
            "mc.bootstrap=50", "hydra.run.dir=exp1", "mc.studies_dir=exp1/studies", "compare.figures=false"]
    code, _, err = in_process(*args)
    assert code == 0, err
    assert "same file" not in err
    studies = sorted((tmp_path / "exp1" / "studies").iterdir())
    assert len(studies) == 4 and all((d / "results.parquet").is_file() for d in studies)
    first = (tmp_path / "exp1" / "table1.csv").read_text()
    code, _, err = in_process("compare", "--from", "exp1", "hydra.run.dir=exp2", "compare.figures=false",
                              "mc.bootstrap=50")
    assert code == 0, err
    assert (tmp_path / "exp2" / "table1.csv").read_text() == first


def test_compare_has_the_adaptive_row_the_stability_split_and_the_estimates_figure(in_process, tmp_path):
    """The adaptive law is a classical row of Table 1, every row is split by open-loop-stable and
    -unstable draws, and the report shows the parameter estimates of a representative unstable run."""
    code, _, err = in_process("compare", "--runs", "30", "--controllers", "nonlinear,adaptive", "--no-progress",
                              "sim.duration=0.3", "mc.bootstrap=10", "threads=1")
    assert code == 0, err
    (out,) = list((tmp_path / "outputs" / "compare").glob("*/*"))
    t = pd.read_csv(out / "table1.csv")
    assert "Adaptive (classical) no d_ż" in t["Control System"].tolist()
    unstable = t["Unstable draws"].iloc[0]
    assert 0 < unstable < 30 and (t["Unstable draws"] == unstable).all()  # the same draws for every row
    for _, row in t.iterrows():  # the split means recombine into the mean
        assert row["Average"] == pytest.approx((row["Mean (stable draws)"] * (30 - unstable)
                                                + row["Mean (unstable draws)"] * unstable) / 30, rel=1e-9)
    fig = out / "figures" / "adaptive-no_zdot-estimates.png"
    assert fig.is_file() and "adaptive-no_zdot-estimates.png" in (out / "README.md").read_text()


@pytest.mark.slow  # about 60 s: two ES trainings and a comparison of four policies (tests/test_seeds.py is fast)
def test_compare_aggregates_a_learned_method_over_its_training_seeds(tmp_path):
    """`compare --seeds es=GLOB` scores every seed's policy on the same runs and writes seeds.{md,csv}
    (IQM with a bootstrap CI, worst and best seed, share beating PD, probability of improvement) and the
    performance profile; the seeds are not rows of Table 1."""
    from fipwc_cli.train.run import train
    from fipwc_cli.validate import compose
    from tests.conftest import run_cli

    tiny = ["agent=es", "agent.es.generations=2", "agent.es.pairs=2", "agent.es.runs=3", "agent.es.eval_every=2",
            "train.eval_runs=3", "sim.duration=0.3", "train.progress=false", "agent.actor_layers=[4]",
            f"train.out_dir={tmp_path / 'models'}"]
    for s in (1, 2):
        train(compose([*tiny, f"seed={s}"]))
    r = run_cli(["compare", "--runs", "8", "--controllers", "pd,nonlinear", "--seeds",
                 f"es={tmp_path / 'models'}/es-seed*", "--no-progress", "sim.duration=0.3", "mc.bootstrap=20",
                 "threads=1"], tmp_path)
    assert r.returncode == 0, r.stderr
    (out,) = list((tmp_path / "outputs" / "compare").glob("*/*"))
    t = pd.read_csv(out / "seeds.csv")
    assert sorted(t["scenario"]) == ["no_zdot", "paper"] and (t["n_seeds"] == 2).all()
    for _, row in t.iterrows():
        assert row["worst_seed_mean"] <= row["iqm"] <= row["best_seed_mean"]
        assert row["ci_low"] <= row["iqm"] <= row["ci_high"]
        assert 0.0 <= row["poi_vs_pd"] <= 1.0 and 0.0 <= row["share_seeds_beating_pd"] <= 1.0
        means = [float(v.split(":")[1]) for v in row["seed_means"].split()]
        df = pd.concat([pd.read_parquet(d / "results.parquet") for d in (out / "studies").glob("es-seed*")])
        got = df[df["scenario"] == row["scenario"]].groupby("controller")["reward"].mean().sort_index().to_list()
        assert means == pytest.approx(got, abs=0.006)  # the per-seed means (2 decimals) are the studies' means
    t1 = pd.read_csv(out / "table1.csv")
    assert not t1["controller"].str.startswith("es-").any()
    assert (out / "figures" / "performance_profile.png").is_file()
    bad = run_cli(["compare", "--runs", "4", "--seeds", f"es={tmp_path}/nothing*", "--no-progress"], tmp_path)
    assert bad.returncode == 2 and "matches no run folder" in bad.stderr
