"""An ES residual over its five training seeds, paired with its base law: agent=es_drift (on the drift law, with
d_ż) and agent=es_tight (on adaptive_tight, without d_ż).

Reads the studies of one `fipwc compare` run (10,000 runs of seed 0; run i draws the same plant and disturbances in
every study, so rows pair by run):

    fipwc compare --runs 10000 --controllers pd,nonlinear,drift_law --scenarios paper \\
        --seeds 'es_drift=docs/seed_runs/es_drift-seed*' --out outputs/esdrift mc.workers=2
    python docs/experiments/es_residual_eval.py outputs/esdrift/studies es_drift drift_law paper
    fipwc compare --runs 10000 --controllers pd,nonlinear,adaptive,adaptive_tight --scenarios no_zdot \\
        --seeds 'es_tight=docs/seed_runs/es_tight-seed*' --out outputs/estight mc.workers=2
    python docs/experiments/es_residual_eval.py outputs/estight/studies es_tight adaptive_tight no_zdot
    (logs: es_drift_eval.log, es_tight_eval.log)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fipwc_cli.results.store import read_results
from fipwc_cli.results.summary import bootstrap_mean_ci


def rewards(studies: Path, prefix: str) -> np.ndarray:
    [p] = [p for p in studies.iterdir() if p.name.startswith(prefix)]
    return read_results(p).sort_values("run").reward.to_numpy()


def boot(x: np.ndarray) -> tuple[float, float]:
    """95% percentile-bootstrap CI of the mean, as every study's ``_summary.json`` gives it (2,000 resamples, seed 0),
    so a row's interval here is the one its study and ``fipwc compare`` report."""
    return bootstrap_mean_ci(x, 2000, seed=0)


def main(studies: Path, method: str, base_name: str, scenario: str) -> None:
    base = rewards(studies, f"{base_name}-{scenario}-")
    nl = rewards(studies, f"nonlinear-{scenario}-")
    print(f"### agent={method}, 10,000 runs of seed 0, {scenario} (95% bootstrap intervals)\n")
    print(f"{base_name} {base.mean():.3f}, nonlinear law {nl.mean():.3f}\n")
    print(f"| training seed | mean | − {base_name}, paired | better / worse | − nonlinear law, paired |")
    print("|---:|---:|---:|---:|---:|")
    gains = []
    for s in range(5):
        w = rewards(studies, f"{method}-seed{s}-{scenario}-")
        d = w - base
        gains.append(d.mean())
        print("| {} | {:.3f} | {:+.3f} [{:+.3f}, {:+.3f}] | {} / {} | {:+.2f} |".format(
            s, w.mean(), d.mean(), *boot(d), int((d > 0).sum()), int((d < 0).sum()), (w - nl).mean()))
    g = np.array(gains)
    print(f"\nover the five seeds: the residual's gain over its base {g.mean():+.3f} (seeds {g.min():+.3f} to "
          f"{g.max():+.3f}); {int((g > 0).sum())} of 5 seeds better than {base_name}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), *sys.argv[2:5])
