"""The clairvoyant bound's rows, paired with the causal laws on the same runs (studies made by `fipwc mc`).

    fipwc mc --controller clairvoyant --runs 1000 --workers 2 --chunk-size 20 disturbance=paper --out outputs/bound
    (and disturbance=no_zdot; and --controller nonlinear / adaptive the same way), then
    python docs/experiments/clairvoyant_bound.py outputs/bound/studies > docs/experiments/clairvoyant_bound.log

For each scenario: each row's mean with its 95% bootstrap interval, its paired gap to the bound on the same runs
(row − bound: negative is worse than the bound), the runs on which the bound is better, and the share of the
bound's gain over the nonlinear law that the row captures, (row − nonlinear) / (bound − nonlinear).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from fipwc_cli.results import store
from fipwc_cli.results.summary import bootstrap_mean_ci


def load(root: Path) -> dict[tuple[str, str], pd.DataFrame]:
    out = {}
    for d in sorted(p for p in root.iterdir() if (p / "results.parquet").is_file()):
        ident = json.loads((d / "_identity.json").read_text())
        df = store.read_results(d).sort_values("run").reset_index(drop=True)
        # keyed by the study's label (ddpg, best, memory are all controller.name=policy), the bound by its kind
        name = "clairvoyant" if ident["controller"]["name"] == "clairvoyant" else str(df["controller"].iloc[0])
        out[(name, str(df["scenario"].iloc[0]))] = df
    return out


def main() -> None:
    studies = load(Path(sys.argv[1]))
    for scen in sorted({s for _, s in studies}):
        rows = {c: df for (c, s), df in studies.items() if s == scen}
        bound, law = rows.get("clairvoyant"), rows.get("nonlinear")
        if bound is None:
            continue
        n = len(bound)
        print(f"\n### {scen}: {n} runs of seed {int(bound['seed'].iloc[0])}\n")
        print("| row | mean | 95% CI | median | gap to bound (paired) | 95% CI | bound better on | share of the "
              "bound's gain |")
        print("|---|---:|---|---:|---:|---|---:|---:|")
        for c, df in sorted(rows.items(), key=lambda kv: kv[1]["reward"].mean()):
            assert (df["run"].to_numpy() == bound["run"].to_numpy()).all() and np.allclose(df["k1"], bound["k1"])
            r = df["reward"].to_numpy()
            lo, hi = bootstrap_mean_ci(r, 2000)
            gap = r - bound["reward"].to_numpy()
            glo, ghi = bootstrap_mean_ci(gap, 2000)
            share = ((r.mean() - law["reward"].mean()) / (bound["reward"].mean() - law["reward"].mean())
                     if law is not None and c != "nonlinear" else 0.0)
            print(f"| {c} | {r.mean():.4g} | [{lo:.4g}, {hi:.4g}] | {np.median(r):.4g} | {gap.mean():.4g} | "
                  f"[{glo:.4g}, {ghi:.4g}] | {int((gap < 0).sum())}/{n} | {share:.1%} |")
        st = bound.get("solver_failures")
        if st is not None:
            print(f"\nBound: solver failures (runs kept at the law's forces) {int(st.sum())}/{n}.")


if __name__ == "__main__":
    main()
