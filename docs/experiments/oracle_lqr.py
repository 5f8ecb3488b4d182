"""How much a controller that knows each run's plant could gain: an oracle LQR per run, on seed 0.

For every run the discrete LQR (Q = diag(reward weights), R = 0.1, as `controller=lqr`) is designed on that
run's own drawn plant (k1, k2, b1, b2, b3), which no deployable controller knows, and the per-run gains run
through the fused kernel on the same 10,000 runs as Table 1. The shipped laws are scored on the same runs;
costs are split between the open-loop-unstable draws and the others.

    python docs/experiments/oracle_lqr.py [--runs 10000]     (about 30 s; log: docs/experiments/oracle_lqr.log)
"""

from __future__ import annotations

import argparse

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.linear import LinearFeedback, lqr_gain
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10000)
    a = ap.parse_args()
    register_configs()
    sc = scenario_from_cfg(compose(["controller=lqr"]))
    runs = np.arange(a.runs)
    pxi, _ = draw_runs(0, runs, 1)
    p = sc.uncertainty.apply(sc.plant, pxi)
    K, stable = np.empty((a.runs, 6)), np.empty(a.runs, dtype=bool)
    for i in range(a.runs):
        pi = sc.plant.replace(**{n: float(getattr(p, n)[i]) for n in UNCERTAIN})
        K[i] = lqr_gain(pi, sc.sim.dt, np.diag(sc.reward.weights), 0.1)[0]
        stable[i] = open_loop_stable(pi)
    rows = [("oracle LQR (knows the plant)", LinearFeedback(K, "oracle_lqr"))]
    rows += [(c, controller_from_cfg(compose([f"controller={c}"]), sc)) for c in ("nonlinear", "best", "ddpg", "pd")]
    print(f"seed 0, runs 0..{a.runs - 1}; open-loop-unstable draws: {(~stable).sum()}")
    print("| controller | scenario | mean | median | mean, unstable draws | mean, stable draws | saturated |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in ("no_zdot", "paper"):
        for label, ctrl in rows:
            r = rollout(ctrl, variant(sc, name), 0, runs)
            w = r.reward
            print(f"| {label} | {name} | {w.mean():.2f} | {np.median(w):.2f} | {w[~stable].mean():.2f} | "
                  f"{w[stable].mean():.2f} | {r.saturated_frac.mean():.3f} |")


if __name__ == "__main__":
    main()
