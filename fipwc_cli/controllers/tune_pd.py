"""Reproducible search for the default PD gains (the paper gives none).

Procedure (``python -m fipwc_cli.controllers.tune_pd``):

1. Tuning set: runs ``0..runs-1`` of study seed ``--seed`` (default 1000), which is
   disjoint from the evaluation seeds (0 by default): different (seed, run) streams.
2. Objective: the mean episode reward, averaged over the paper's two scenarios
   (all disturbances on, and d_ż off) with the paper's uncertainty, F_max = 20 N.
   That is the number Table 1 reports, so the baseline is tuned for it.
3. Search: Nelder-Mead (scipy) over the six gains
   ``[kp_phi, kd_phi, kp_theta, kd_theta, kp_z, kd_z]`` from several starting points
   (zero and a few stabilising guesses); the best point found is printed as YAML for
   ``conf/controller/pd.yaml``.

The search uses the batch MC engine, so each objective evaluation is a real
MC study on the tuning set.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from fipwc_cli.controllers.linear import PDGains, pd
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import Scenario, rollout
from fipwc_cli.transition import RewardSpec

NAMES = ("kp_phi", "kd_phi", "kp_theta", "kd_theta", "kp_z", "kd_z")
STARTS = (
    (0, 0, 0, 0, 0, 0),
    (-1, 0, -1, 0, 0, 0),
    (5, 0.5, 5, 0.5, -1, -1),
    (10, 1, 10, 1, -2, -2),
)


def scenarios(F_max: float = 20.0) -> list[Scenario]:
    d = OUDisturbance()
    no_zdot = dataclasses.replace(d, zdot=dataclasses.replace(d.zdot, enabled=False))
    return [Scenario(PlantParams(), dist, Uncertainty(), SimParams(F_max=F_max), RewardSpec())
            for dist in (d, no_zdot)]


def objective(g: np.ndarray, scs: list[Scenario], seed: int, runs: int) -> float:
    """Mean reward over the scenarios for gains g (higher is better)."""
    c = pd(PDGains(**dict(zip(NAMES, map(float, g), strict=True))))
    return float(np.mean([rollout(c, s, seed, np.arange(runs)).reward.mean() for s in scs]))


def tune(seed: int = 1000, runs: int = 200, maxfev: int = 120, verbose: bool = True) -> tuple[np.ndarray, float]:
    from scipy.optimize import minimize

    scs = scenarios()
    best_g, best_v = None, -np.inf
    for x0 in STARTS:
        res = minimize(lambda g: -objective(g, scs, seed, runs), np.asarray(x0, float), method="Nelder-Mead",
                       options={"maxfev": maxfev, "xatol": 1e-2, "fatol": 0.5,
                                "initial_simplex": np.asarray(x0, float) + np.vstack([np.zeros(6),
                                                                                      np.eye(6)])})
        if verbose:
            print(f"start {x0}: objective {-res.fun:,.2f} at {np.round(res.x, 3).tolist()} ({res.nfev} evals)")
        if -res.fun > best_v:
            best_g, best_v = res.x, -res.fun
    return best_g, best_v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1000, help="tuning study seed (disjoint from evaluation)")
    ap.add_argument("--runs", type=int, default=200, help="runs per scenario in the tuning set")
    ap.add_argument("--maxfev", type=int, default=120, help="objective evaluations per start")
    a = ap.parse_args()
    g, v = tune(a.seed, a.runs, a.maxfev)
    print(f"\nbest objective {v:,.2f}; conf/controller/pd.yaml gains:")
    for n, x in zip(NAMES, g, strict=True):
        print(f"  {n}: {x:.4g}")


if __name__ == "__main__":
    main()
