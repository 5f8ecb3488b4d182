"""A learned method's statistics over its training seeds (fipwc_cli/report/seeds.py), against hand
computations on synthetic paired runs."""

import numpy as np
import pandas as pd
import pytest

from fipwc_cli.report import seeds as S


def _frame():
    rng = np.random.default_rng(0)
    runs = np.arange(400)
    base = -np.abs(rng.normal(10, 5, runs.size))
    rows = {"pd": base - 3.0, "nonlinear": base}
    offsets = {"m-s0": 1.0, "m-s1": 0.5, "m-s2": -0.5, "m-s3": 2.0, "m-s4": -4.0}
    for k, off in offsets.items():
        rows[k] = base + off + rng.normal(0, 0.1, runs.size)
    df = pd.concat([pd.DataFrame({"controller": c, "scenario": "paper", "run": runs, "reward": r})
                    for c, r in rows.items()])
    methods = {"m": [{"label": k, "seed": i, "train_wall_s": 100.0 * (i + 1), "shipped": i == 0}
                     for i, k in enumerate(offsets)]}
    return df, methods, rows


def test_iqm_probability_of_improvement_and_the_seed_table():
    df, methods, rows = _frame()
    t = S.aggregate(df, methods, reps=300)
    (row,) = t.to_dict("records")
    means = np.array([rows[k].mean() for k in ("m-s0", "m-s1", "m-s2", "m-s3", "m-s4")])
    middle = np.sort(means)[1:4]  # 5 seeds: trim 25% each side (1.25 seeds) as scipy's trim_mean does
    assert row["iqm"] == pytest.approx(S.iqm(means)) and np.sort(means)[0] < row["iqm"] < np.sort(means)[-1]
    assert row["iqm"] == pytest.approx(middle.mean(), abs=0.5)
    assert row["worst_seed_mean"] == pytest.approx(means.min()) and row["best_seed_mean"] == pytest.approx(means.max())
    assert row["ci_low"] <= row["iqm"] <= row["ci_high"]
    nl, pdm = rows["nonlinear"].mean(), rows["pd"].mean()
    assert row["poi_vs_nonlinear"] == pytest.approx(np.mean(means > nl)) == 0.6  # 3 of 5 seeds above the law
    assert row["poi_vs_pd"] == pytest.approx(np.mean(means > pdm)) == 0.8
    assert row["share_seeds_beating_pd"] == 0.8  # seed 4 (-4 + PD's +3 offset) is worse than PD: a paired loss
    assert row["median_train_wall_s"] == 300.0 and row["shipped_seed_rank"] == "2 of 5"
    assert "m" in S.markdown(t) and "0:" in row["seed_means"]
    # the typical run: each seed's median against PD's, and the seeds beating PD in both mean and median
    medians = np.array([np.median(rows[k]) for k in ("m-s0", "m-s1", "m-s2", "m-s3", "m-s4")])
    assert row["seed_medians"].split() == [f"{i}:{v:.2f}" for i, v in enumerate(medians)]
    assert (row["pd_mean"], row["pd_median"]) == (pytest.approx(pdm), pytest.approx(np.median(rows["pd"])))
    assert row["share_seeds_beating_pd_mean_and_median"] == 0.8
    assert "seeds beating both: 80%" in S.markdown(t)


def test_probability_of_improvement_counts_ties_half():
    assert S.probability_of_improvement([1.0, 2.0], [1.0]) == 0.75
    assert S.probability_of_improvement([0.0], [1.0, -1.0]) == 0.5
