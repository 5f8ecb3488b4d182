"""Per-run rewards of controllers on chosen runs of a tuning seed, with d_ż: where a planner's tail comes from.

Prints each controller's mean, worst run and solver failures, then one line per run: the rewards in the order given,
the run's springs k1, k2 [N/m], the solver failures and the largest |φ| [deg] (a spun link shows as hundreds).

    python docs/experiments/ce_planner_check.py 1002 0,1,...,199 ce_ilqr,drift_law > ce_planner_check_1002.log
    python docs/experiments/ce_planner_check.py 1002 162,404,... ce_ilqr,drift_law > ce_planner_check_1002_weak.log
    (the second list: every run of seed 1002's first 2,500 with min(k1, k2) < 0.15 N/m, the draws whose
    filter estimates ran away on seeds 0 and 1003)
"""

from __future__ import annotations

import sys

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose


def main(seed: int, runs: np.ndarray, controllers: list[str]) -> None:
    register_configs()
    out = {}
    for c in controllers:
        cfg = compose([f"controller={c}", "disturbance=paper", f"seed={seed}"])
        sc = scenario_from_cfg(cfg)
        r = rollout(controller_from_cfg(cfg, sc), sc, seed, runs)
        out[c] = r
        print(c, f"mean {r.reward.mean():.1f}", f"min {r.reward.min():.1f}", "fail", r.solver_failures.sum(),
              flush=True)
    first = out[controllers[0]]
    for j, i in enumerate(runs):
        print(i, " ".join(f"{out[c].reward[j]:9.1f}" for c in controllers),
              f"k={first.params['k1'][j]:.3f},{first.params['k2'][j]:.3f}",
              "fail", [int(out[c].solver_failures[j]) for c in controllers],
              "maxphi", [int(out[c].max_abs_phi_deg[j]) for c in controllers])


if __name__ == "__main__":
    main(int(sys.argv[1]), np.array([int(r) for r in sys.argv[2].split(",")]), sys.argv[3].split(","))
