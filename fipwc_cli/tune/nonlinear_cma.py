"""Reproducible CMA-ES search for the coefficients of ``controller=nonlinear``.

Procedure (``python -m fipwc_cli.tune.nonlinear_cma``):

1. Tuning set: runs ``0..runs-1`` of study seed ``--seed`` (default 1000, as for the PD gains),
   disjoint from the evaluation seed 0 and from training's validation seed 10000.
2. Objective: the mean episode reward averaged over the paper's two scenarios (all disturbances
   on, and d_ż off), paper uncertainty, F_max = 20 N: the number Table 1 reports, so the
   baseline is tuned for it exactly as the PD gains are.
3. Search: CMA-ES (the ``cma`` package) over the 10 coefficients of
   :mod:`fipwc_cli.controllers.nonlinear`, started from the tuned PD gains mapped onto the law's
   linear terms, with a fixed seed. Each generation's candidates are evaluated together in one
   batch on the same runs (:func:`fipwc_cli.sim.population.evaluate`).

The best point is printed as YAML for ``conf/controller/nonlinear.yaml``; ``--log`` keeps the
per-generation record (docs/nonlinear_tuning.log).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fipwc_cli.controllers.nonlinear import NAMES, NonlinearLaw
from fipwc_cli.sim.population import evaluate
from fipwc_cli.tune.pd_paper_fit import scenarios

# Tuned PD (conf/controller/pd.yaml) on the linear terms: kp_phi, kd_phi, kp_theta, kd_theta, kp_z, kd_z.
PD_START = (-1.013, 0.0, -0.4204, 0.0, -0.05049, 0.1046, 0.06849, -0.6124, 0.0, 0.0)


def objective(thetas: np.ndarray, scs, seed: int, runs: int) -> np.ndarray:
    """Mean reward over scenarios for each candidate (P,) (higher is better)."""
    r = evaluate(NonlinearLaw, thetas, scs, seed, np.arange(runs))
    return r.mean(axis=2).mean(axis=1)


def tune(seed: int = 1000, runs: int = 200, generations: int = 60, popsize: int = 16, sigma0: float = 1.0,
         cma_seed: int = 1, log=None) -> tuple[np.ndarray, float]:
    import cma

    scs = scenarios()
    es = cma.CMAEvolutionStrategy(list(PD_START), sigma0, {"popsize": popsize, "seed": cma_seed, "verbose": -9})
    best_x, best_v = np.asarray(PD_START), float(objective(np.asarray([PD_START]), scs, seed, runs)[0])
    t0 = time.perf_counter()
    for g in range(generations):
        xs = np.asarray(es.ask())
        v = objective(xs, scs, seed, runs)
        es.tell(list(xs), list(-v))
        j = int(np.argmax(v))
        if v[j] > best_v:
            best_x, best_v = xs[j].copy(), float(v[j])
        line = (f"gen {g + 1:3d}  best {v[j]:10.2f}  median {np.median(v):10.2f}  overall {best_v:10.2f}  "
                f"sigma {es.sigma:.3f}  {time.perf_counter() - t0:6.1f}s")
        print(line, file=log or sys.stdout, flush=True)
    return best_x, best_v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1000, help="tuning study seed (disjoint from evaluation)")
    ap.add_argument("--runs", type=int, default=200, help="runs per scenario in the tuning set")
    ap.add_argument("--generations", type=int, default=60)
    ap.add_argument("--popsize", type=int, default=16)
    ap.add_argument("--sigma0", type=float, default=1.0)
    ap.add_argument("--cma-seed", type=int, default=1)
    a = ap.parse_args()
    x, v = tune(a.seed, a.runs, a.generations, a.popsize, a.sigma0, a.cma_seed)
    print(f"\nbest objective {v:,.2f}; conf/controller/nonlinear.yaml params:")
    for n, p in zip(NAMES, x, strict=True):
        print(f"  {n}: {p:.5g}")


if __name__ == "__main__":
    main()
