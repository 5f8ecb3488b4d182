"""The tutorial (docs/tutorials/quickstart.py, a Jupytext notebook) runs as written, on small run counts."""

from __future__ import annotations

import runpy
from pathlib import Path

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorials" / "quickstart.py"


def test_the_quickstart_tutorial_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FIPWC_TUTORIAL_OUT", str(tmp_path))
    monkeypatch.setenv("FIPWC_TUTORIAL_RUNS", "20")
    monkeypatch.setenv("FIPWC_TUTORIAL_DURATION", "0.5")
    runpy.run_path(str(TUTORIAL), run_name="__main__")
    out = capsys.readouterr().out
    assert "damped PD" in out and "better on" in out
    assert (tmp_path / "pd_cost_vs_k1.png").stat().st_size > 1000
    assert len(list((tmp_path / "studies").iterdir())) == 1
