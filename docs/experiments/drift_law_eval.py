"""The drift law's rows on seed 0: 10,000 runs per scenario paired with the nonlinear law, and against the bound.

Reads the studies that ``fipwc mc`` wrote (``--out outputs/drift_law``) and the bound's (``outputs/bound/studies``),
each keyed by its label and scenario, and recomputes the cost by term (``clairvoyant_terms.terms``: runs 0-99 for
the three rows, the bound included (minutes for its solves), and runs 0-999 for the two causal laws). Evaluation
only: seed 0 was never used to tune or select anything.

    fipwc mc --controller drift_law --runs 10000 --workers 1 disturbance=paper --out outputs/drift_law
    (and disturbance=no_zdot, and --controller nonlinear likewise), then
    python docs/experiments/drift_law_eval.py outputs/drift_law/studies outputs/bound/studies \
        > docs/experiments/drift_law_eval.log
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clairvoyant_bound import load
from clairvoyant_terms import terms

from fipwc_cli.results.summary import bootstrap_mean_ci

COLS = ("z", "ż", "φ", "φ̇", "θ", "θ̇", "F", "total", "rms F", "saturated %")


def ci(r: np.ndarray) -> str:
    lo, hi = bootstrap_mean_ci(r, 2000)
    return f"{r.mean():.2f} [{lo:.2f}, {hi:.2f}]"


def table(rows: dict[str, dict[str, float]], title: str) -> None:
    print(f"\n### {title}\n")
    print("| row | " + " | ".join(COLS) + " |\n|---|" + "---:|" * len(COLS))
    for c, r in rows.items():
        print(f"| {c} | " + " | ".join(f"{r[k]:.2f}" for k in COLS) + " |")


def rows_10k(mine: dict, scen: str) -> None:
    law, new = mine[("nonlinear", scen)], mine[("drift_law", scen)]
    assert (law["run"].to_numpy() == new["run"].to_numpy()).all() and np.allclose(law["k1"], new["k1"])
    a, b = law["reward"].to_numpy(), new["reward"].to_numpy()
    d = b - a
    lo, hi = bootstrap_mean_ci(d, 2000)
    print(f"\n### {scen}: {len(a)} runs of seed {int(law['seed'].iloc[0])}\n")
    print("| row | mean [95% CI] | median | p5 |\n|---|---|---:|---:|")
    for c, r in (("nonlinear", a), ("drift_law", b)):
        print(f"| {c} | {ci(r)} | {np.median(r):.2f} | {np.percentile(r, 5):.2f} |")
    print(f"\nPaired gain drift_law − nonlinear: {d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}] per run, better on "
          f"{(d > 0).sum()}, worse on {(d < 0).sum()}, equal on {(d == 0).sum()} of {len(d)} runs.")


def against_bound(mine: dict, bound: dict, scen: str) -> None:
    bd = bound[("clairvoyant", scen)]
    n = len(bd)
    print(f"\n### {scen}: on the bound's {n} runs (runs 0-{n - 1} of seed 0)\n")
    print("| row | mean [95% CI] | gap to bound (paired) [95% CI] | share of the bound's gain |\n|---|---|---|---:|")
    law = mine[("nonlinear", scen)].iloc[:n]
    for c, df in (("nonlinear", law), ("drift_law", mine[("drift_law", scen)].iloc[:n]), ("bound", bd)):
        assert (df["run"].to_numpy() == bd["run"].to_numpy()).all() and np.allclose(df["k1"], bd["k1"])
        r = df["reward"].to_numpy()
        gap = r - bd["reward"].to_numpy()
        glo, ghi = bootstrap_mean_ci(gap, 2000) if c != "bound" else (0.0, 0.0)
        share = (r.mean() - law["reward"].mean()) / (bd["reward"].mean() - law["reward"].mean())
        print(f"| {c} | {ci(r)} | {gap.mean():.2f} [{glo:.2f}, {ghi:.2f}] | {share:.1%} |")


def main() -> None:
    mine, bound = load(Path(sys.argv[1])), load(Path(sys.argv[2]))
    for scen in ("paper", "no_zdot"):
        rows_10k(mine, scen)
        against_bound(mine, bound, scen)
    for n, ctrls in ((100, ("nonlinear", "drift_law", "clairvoyant")), (1000, ("nonlinear", "drift_law"))):
        rows = {c: terms(c, "paper", np.arange(n)) for c in ctrls}
        table(rows, f"paper: mean cost per run by term, runs 0-{n - 1} of seed 0")
        if "clairvoyant" in rows:
            law, new, bd = rows["nonlinear"], rows["drift_law"], rows["clairvoyant"]
            print("\nShare of the bound's gain by term, (law − drift_law) / (law − bound): " + ", ".join(
                f"{k} {(law[k] - new[k]) / (law[k] - bd[k]):.0%}" for k in ("φ", "θ", "φ̇", "θ̇", "F", "total")
                if abs(law[k] - bd[k]) > 0.5))


if __name__ == "__main__":
    main()
