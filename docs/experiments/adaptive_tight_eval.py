"""controller=adaptive_tight on 10,000 runs of seed 0 per scenario, paired with adaptive, nonlinear and the bound.

The studies are `fipwc mc` studies (the commands below); this script only reads their Parquet results. Run i of
seed 0 draws the same plant and disturbances in every study, so rows are paired by run. The bound's study covers
runs 0-999 (it costs about 0.4 core-s a run per warm start without d_ż).

    for s in no_zdot paper; do for c in adaptive_tight adaptive nonlinear; do
        fipwc mc --controller $c --runs 10000 --workers 1 disturbance=$s --out outputs/tight; done; done
    fipwc mc --controller clairvoyant --runs 1000 --workers 1 --chunk-size 20 disturbance=no_zdot \\
        'controller.warm_start=[adaptive_tight,adaptive]' --out outputs/tight
    python docs/experiments/adaptive_tight_eval.py outputs/tight/studies   (log: adaptive_tight_eval.log)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fipwc_cli.results.store import read_results
from fipwc_cli.results.summary import bootstrap_mean_ci

FALL = -10.0


def load(studies: Path, label: str, scenario: str):
    found = [p for p in studies.iterdir() if p.name.startswith(f"{label}-{scenario}-")]
    if len(found) != 1:
        return None
    return read_results(found[0]).sort_values("run").reset_index(drop=True)


def boot(x: np.ndarray) -> tuple[float, float]:
    """95% percentile-bootstrap CI of the mean, as every study's ``_summary.json`` gives it (2,000 resamples, seed 0),
    so a row's interval here is the one its study and ``fipwc compare`` report."""
    return bootstrap_mean_ci(x, 2000, seed=0)


def main(studies: Path) -> None:
    for scenario in ("no_zdot", "paper"):
        rows = {c: load(studies, c, scenario) for c in ("adaptive_tight", "adaptive", "nonlinear")}
        t = rows["adaptive_tight"].reward.to_numpy()
        print(f"\n### {scenario}: 10,000 runs of seed 0 (95% bootstrap intervals of the mean)\n")
        print("| row | mean | median | runs < −10 | their share of the mean | the rest | worst | "
              "adaptive_tight − row, paired | better / worse |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name, df in rows.items():
            w = df.reward.to_numpy()
            lo, hi = boot(w)
            bad = w < FALL
            cell = "" if name == "adaptive_tight" else "{:+.4f} [{:+.4f}, {:+.4f}]".format((t - w).mean(), *boot(t - w))
            bw = "" if name == "adaptive_tight" else f"{int((t > w).sum())} / {int((t < w).sum())}"
            falls = (f"{bad.sum()} | {w[bad].sum() / w.size:.4f} | {w[~bad].mean():.4f}" if scenario == "no_zdot"
                     else "— | — | —")  # with d_ż every run falls: the split says nothing
            print(f"| {name} | {w.mean():.4f} [{lo:.4f}, {hi:.4f}] | {np.median(w):.4f} | {falls} | {w.min():.1f} | "
                  f"{cell} | {bw} |")
        if scenario == "no_zdot":
            w = t
            bad = np.where(w < FALL)[0]
            d = rows["adaptive_tight"]
            print("\nadaptive_tight's runs below −10 (run, k1, k2, adaptive_tight, adaptive):")
            for i in bad:
                print(f"  {i}: k1 {d.k1[i]:.3f} k2 {d.k2[i]:.3f}  {w[i]:.1f}  {rows['adaptive'].reward[i]:.1f}")
            bound = load(studies, "Clairvoyant bound (oracle)", scenario)
            if bound is not None:
                n = len(bound)
                b = bound.reward.to_numpy()
                print(f"\n#### The clairvoyant bound on runs 0-{n - 1} "
                      "(warm-started from adaptive_tight and adaptive)\n")
                print("| row | mean on these runs | row − bound, paired | bound better on |")
                print("|---|---:|---:|---:|")
                lo, hi = boot(b)
                print(f"| bound | {b.mean():.4f} [{lo:.4f}, {hi:.4f}] | | |")
                for name, df in rows.items():
                    w = df.reward.to_numpy()[:n]
                    print("| {} | {:.4f} | {:+.4f} [{:+.4f}, {:+.4f}] | {} |".format(
                        name, w.mean(), (w - b).mean(), *boot(w - b), int((b > w).sum())))


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/tight/studies"))
