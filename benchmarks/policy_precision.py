"""Cost of ``controller.precision=float32`` (SB3's ``model.predict``, one torch call per row) against the default
float64 numpy actor, on the same runs, in one process on one thread.

    python benchmarks/policy_precision.py [--runs 200] [--policy shipped:ddpg]

Prints the wall time of each and the ratio, and how many runs agree within 1e-6 (the closed loop is chaotic:
the two are different roundings of the same policy, so single runs may part while the means agree).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--policy", default="shipped:ddpg")
    args = ap.parse_args()
    import torch

    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.validate import compose

    torch.set_num_threads(1)
    runs = np.arange(args.runs)
    out = {}
    for prec in ("float64", "float32"):
        cfg = compose(["controller=policy", f"controller.path='{args.policy}'", f"controller.precision={prec}"])
        sc = scenario_from_cfg(cfg)
        ctrl = controller_from_cfg(cfg, sc)
        rollout(ctrl, sc, 0, runs[:2])  # warm-up (numba, torch)
        t0 = time.perf_counter()
        out[prec] = (rollout(ctrl, sc, 0, runs).reward, time.perf_counter() - t0)
        print(f"{prec}: {out[prec][1]:6.2f} s for {args.runs} runs, mean {out[prec][0].mean():,.2f}", flush=True)
    a, b = out["float64"][0], out["float32"][0]
    print(f"float32 / float64 wall time: {out['float32'][1] / out['float64'][1]:.1f}x; runs agreeing within 1e-6: "
          f"{int(np.sum(np.isclose(a, b, rtol=1e-6)))} of {args.runs}; mean difference {b.mean() - a.mean():+.3f}")


if __name__ == "__main__":
    main()
