"""agent=es_drift (ES over a ±5 N residual on the drift law) over five training seeds, paired with its base law.

Reads the studies of one `fipwc compare` run (10,000 runs of seed 0, with d_ż; run i draws the same plant and
disturbances in every study, so rows pair by run):

    fipwc compare --runs 10000 --controllers pd,nonlinear,drift_law --scenarios paper \\
        --seeds 'es_drift=docs/seed_runs/es_drift-seed*' --out outputs/esdrift mc.workers=2
    python docs/experiments/es_drift_eval.py outputs/esdrift/studies   (log: es_drift_eval.log)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fipwc_cli.results.store import read_results

RNG = np.random.default_rng(0)


def rewards(studies: Path, prefix: str) -> np.ndarray:
    [p] = [p for p in studies.iterdir() if p.name.startswith(prefix)]
    return read_results(p).sort_values("run").reward.to_numpy()


def boot(x: np.ndarray, n: int = 4000) -> tuple[float, float]:
    m = np.array([x[RNG.integers(0, x.size, x.size)].mean() for _ in range(n)])
    lo, hi = np.percentile(m, [2.5, 97.5])
    return float(lo), float(hi)


def main(studies: Path) -> None:
    base = rewards(studies, "drift_law-paper-")
    nl = rewards(studies, "nonlinear-paper-")
    print("### agent=es_drift, 10,000 runs of seed 0 with d_ż (95% bootstrap intervals)\n")
    print(f"drift law {base.mean():.3f}, nonlinear law {nl.mean():.3f}\n")
    print("| training seed | mean | − drift law, paired | better / worse | − nonlinear law, paired |")
    print("|---:|---:|---:|---:|---:|")
    gains = []
    for s in range(5):
        w = rewards(studies, f"es_drift-seed{s}-paper-")
        d = w - base
        gains.append(d.mean())
        print("| {} | {:.3f} | {:+.3f} [{:+.3f}, {:+.3f}] | {} / {} | {:+.2f} |".format(
            s, w.mean(), d.mean(), *boot(d), int((d > 0).sum()), int((d < 0).sum()), (w - nl).mean()))
    g = np.array(gains)
    print(f"\nover the five seeds: the residual's gain over its base {g.mean():+.3f} (seeds {g.min():+.3f} to "
          f"{g.max():+.3f}); {int((g > 0).sum())} of 5 seeds better than the drift law")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/esdrift/studies"))
