"""``compare=paper_setting``: Table 1 in the reading that fits the paper's PD rows best, applied to every study."""

import json

import pandas as pd
import pytest
from omegaconf import OmegaConf

from fipwc_cli.commands.compare import study_overrides
from fipwc_cli.report import tables
from fipwc_cli.validate import compose

SETTING = ("disturbance.sigma_is", "uncertainty.spread", "sim.F_max")


def test_preset_sets_the_reading_and_the_rows():
    cfg, default = compose(["compare=paper_setting"]), compose([])
    assert [OmegaConf.select(cfg, k) for k in SETTING] != [OmegaConf.select(default, k) for k in SETTING]
    assert list(cfg.compare.controllers)[:3] == ["pd_paper_fit", "pd_textbook", "zero"]
    assert {"lqr", "ddpg"} <= set(cfg.compare.controllers)
    assert list(cfg.compare.scenarios) == ["no_zdot", "paper"]


def test_the_reading_applies_to_every_study():
    cfg = compose(["compare=paper_setting"])
    want = [OmegaConf.select(cfg, k) for k in SETTING]
    studies = study_overrides(cfg, ["compare=paper_setting", "mc.runs=10"])
    assert len(studies) == 2 * len(cfg.compare.controllers)
    for ovs in studies:
        s = compose(ovs)
        assert [OmegaConf.select(s, k) for k in SETTING] == want, ovs
    # A user's own override still wins, for every study too.
    ovs = study_overrides(cfg, ["compare=paper_setting", "disturbance.sigma_is=diffusion"])[0]
    assert compose(ovs).disturbance.sigma_is == "diffusion"


def test_pd_presets_are_pd_rows_beside_the_paper():
    """The row kind comes from the study's controller kind (its identity's controller.name), not its label."""
    assert tables.kind("pd") == "pd" and tables.kind("policy") == "drl" and tables.kind("lqr") == "lqr"
    assert tables.row_label("pd_textbook", "no_zdot+unbounded", "pd") == "PD (textbook) no d_ż [unbounded]"
    # fipwc tune's presets are the classical law they tune, not a learned policy
    assert tables.row_label("pd_tuned", "paper", "pd") == "PD (tuned)"
    assert tables.row_label("nonlinear_tuned", "paper", "nonlinear") == "Nonlinear feedback (tuned)"
    assert tables.row_label("ddpg_tuned", "paper", "policy") == "DRL (ddpg_tuned)"
    # a PD preset with a name of its own is a PD row (it was "DRL (stiff_pd)" when read from the label)
    assert tables.row_label("stiff_pd", "paper", "pd") == "PD (stiff_pd)"
    assert tables.row_label("best", "paper", "policy") == "Best learned (ES on nonlinear)"
    df = pd.DataFrame({"controller": ["pd_paper_fit"] * 3 + ["pd_textbook"] * 3 + ["stiff_pd"] * 3,
                       "law": "pd", "scenario": "paper+unbounded",
                       "reward": [-1.0, -2.0, -3.0] * 3, "diverged": False, "run": [0, 1, 2] * 3})
    t = tables.table1(df, resamples=0)
    assert t["Control System"].tolist() == ["PD (fitted to the paper) [unbounded]", "PD (textbook) [unbounded]",
                                            "PD (stiff_pd) [unbounded]"]
    assert (t["Paper Average"] == -79005.72).all()


def test_cli_compare_in_the_paper_setting(in_process, tmp_path):
    # in-process (tests/conftest.in_process): the preset's rule for every study, not process behaviour
    code, _, err = in_process("compare", "compare=paper_setting", "--runs", "4", "--controllers",
                              "pd_paper_fit,pd_textbook,zero", "--no-progress", "sim.duration=0.2", "mc.bootstrap=10",
                              "compare.figures=false", "threads=1")
    assert code == 0, err
    (out,) = list((tmp_path / "outputs" / "compare").glob("*/*"))
    cfg = compose(["compare=paper_setting"])
    want = [OmegaConf.select(cfg, k) for k in SETTING]
    idents = [json.loads(f.read_text()) for f in (out / "studies").glob("*/_identity.json")]
    assert len(idents) == 6
    for i in idents:
        got = [i["disturbance"]["sigma_is"], i["uncertainty"]["spread"], i["sim"]["F_max"]]
        assert got == want
    t = pd.read_csv(out / "table1.csv")
    pd_rows = t[t["controller"].isin(["pd_paper_fit", "pd_textbook"])]
    assert len(pd_rows) == 4 and pd_rows["Paper Average"].notna().all()
    if cfg.sim.F_max is None:
        assert "Actuator limit F_max: none (sim.F_max=null)." in (out / "README.md").read_text()
    code, _, err = in_process("compare", "--from", str(out), "mc.bootstrap=10", "compare.figures=false")
    assert code == 0, err


@pytest.mark.parametrize("key", SETTING)
def test_each_setting_key_is_documented_in_the_preset(key):
    from fipwc_cli.paths import conf_dir

    text = (conf_dir() / "compare" / "paper_setting.yaml").read_text()
    assert key.split(".")[-1] in text
