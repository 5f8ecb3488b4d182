"""Table 1 with a clairvoyant bound study: each row's paired gap to the bound and its share of the bound's gain."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from fipwc_cli.report.tables import table1, table1_display


def _results(with_bound: bool = True) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    law_r = -250 + rng.normal(size=40)
    rewards = {"nonlinear": law_r, "adaptive": law_r + 10.0}
    if with_bound:
        rewards["Clairvoyant bound (oracle)"] = law_r + 80.0
    laws = {"nonlinear": "nonlinear", "adaptive": "adaptive", "Clairvoyant bound (oracle)": "clairvoyant"}
    for c, r in rewards.items():
        for i, v in enumerate(r):
            rows.append({"controller": c, "scenario": "paper", "run": i, "reward": v, "diverged": False,
                         "law": laws[c], "open_loop_stable": True})
    return pd.DataFrame(rows)


def test_every_row_gets_its_paired_gap_to_the_bound_and_its_share_of_the_gain():
    t = table1(_results(), resamples=50).set_index("controller")
    assert t.loc["adaptive", "Gap to bound"] == pytest.approx(-70.0)
    assert t.loc["nonlinear", "Gap to bound"] == pytest.approx(-80.0)
    assert t.loc["Clairvoyant bound (oracle)", "Gap to bound"] == pytest.approx(0.0)
    assert t.loc["adaptive", "Share of the bound's gain"] == pytest.approx(10 / 80)
    shown = table1_display(t.reset_index())
    assert "Gap to bound (paired)" in shown.columns and "12.5%" in set(shown["Share of the bound's gain"])
    assert "Clairvoyant bound (oracle)" in set(shown["Control System"])


def test_without_a_bound_the_table_is_as_before():
    t = table1(_results(with_bound=False), resamples=50)
    assert "Gap to bound" not in t.columns and "Gap to bound (paired)" not in table1_display(t).columns
