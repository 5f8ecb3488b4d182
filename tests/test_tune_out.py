"""`fipwc tune --out DIR` writes its preset to DIR/conf, never into the package, and every command with the same
--out finds it."""

from __future__ import annotations

import hashlib

import pytest
import yaml

from fipwc_cli.composition import compose
from fipwc_cli.paths import conf_dir

FAST = ["--runs", "5", "sim.duration=0.3"]


def _tree_hash(root) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


@pytest.fixture
def cli(in_process):
    """``fipwc ARGS`` in this process (``tests/conftest.in_process``)."""
    return in_process


def test_tune_writes_its_preset_under_out_and_mc_finds_it(tmp_path, cli):
    before = _tree_hash(conf_dir())
    code, out, err = cli("tune", "pd", "--trials", "2", *FAST, "--out", "X")
    assert code == 0, err
    assert _tree_hash(conf_dir()) == before  # the package's conf/ (the tracked presets) is unchanged
    f = tmp_path / "X" / "conf" / "controller" / "pd_retuned.yaml"
    preset = yaml.safe_load(f.read_text())
    assert preset["name"] == "pd" and preset["label"] == "pd_retuned"
    assert "select it with controller=pd_retuned and --out X" in out
    # compose (the up-front checks, compare) and launch (Hydra's run) both search X/conf
    assert compose(["out_dir=X", "controller=pd_retuned"]).controller.gains == preset["gains"]
    code, out, err = cli("mc", "--out", "X", "--controller", "pd_retuned", "--runs", "4", "sim.duration=0.3",
                         "--no-progress")
    assert code == 0, err
    assert len(list((tmp_path / "X" / "studies").glob("pd_retuned-paper-*/results.parquet"))) == 1
    # another tune.name writes another preset; the shipped pd_tuned still means the shipped file
    code, _, err = cli("tune", "pd", "--trials", "1", *FAST, "--out", "X", "tune.name=pd_b")
    assert code == 0, err
    assert (tmp_path / "X" / "conf" / "controller" / "pd_b_retuned.yaml").is_file()
    shipped = yaml.safe_load((conf_dir() / "controller" / "pd_tuned.yaml").read_text())
    assert compose(["out_dir=X", "controller=pd_tuned"]).controller.gains == shipped["gains"]
    assert _tree_hash(conf_dir()) == before


@pytest.mark.parametrize("args,msg", [
    (["tune.preset=pd_tuned"], "tune.preset='pd_tuned' would replace a shipped preset"),
    (["tune.preset=es_memory"], "tune.preset='es_memory' would replace a shipped preset"),
    (["tune.name=pd", "tune.preset=mine", f"tune.preset_dir={conf_dir()}"], "is fipwc's own conf/ folder"),
])
def test_a_shipped_name_or_the_package_folder_is_refused(tmp_path, cli, args, msg):
    before = _tree_hash(conf_dir())
    code, _, err = cli("tune", "pd", "--trials", "1", *FAST, "--out", "X", *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and msg in lines[0], err
    assert not (tmp_path / "X").exists() and _tree_hash(conf_dir()) == before


def test_a_residual_base_may_be_a_preset_under_out(tmp_path):
    """`fipwc tune` writes presets to <out>/conf; agent.residual.base finds them there too (after the package's)."""
    from fipwc_cli.errors import ConfigError as CE
    from fipwc_cli.paths import controller_preset

    d = tmp_path / "conf" / "controller"
    d.mkdir(parents=True)
    (d / "my_pd.yaml").write_text("defaults:\n  - pd_schema\n  - _self_\nname: pd\nlabel: my_pd\n"
                                  "gains: {kp_phi: 1.0}\n")
    assert controller_preset("my_pd", str(tmp_path))["gains"] == {"kp_phi": 1.0}
    assert controller_preset("pd", str(tmp_path))["name"] == "pd"  # the package's file
    with pytest.raises(CE, match="my_pd"):
        controller_preset("nothing_here", str(tmp_path))
