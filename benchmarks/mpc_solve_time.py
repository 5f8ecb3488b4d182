"""Time per solve of controller=mpc / mpc_hybrid (mean, median, 95th percentile and worst), and time per step.

Runs --runs runs of held-out seed 1000 (never the evaluation seed 0) of the given scenario through the engine
(fipwc_cli.sim.batch.rollout, which hands an oracle its drawn plants) under each preset, with the presets' own
settings plus any overrides, and prints the wall time of every solve (CasADi's solver call, as the controller
records it), the share of failed solves and the controller's time per engine step (solves and everything else). The
build (CasADi's graph and the solver's set-up) is timed separately. Use one thread for figures comparable with the
log (NUMBA_NUM_THREADS=1 ...).

    python benchmarks/mpc_solve_time.py [--runs 5] [--scenario paper|no_zdot] [--controllers mpc,mpc_hybrid]
                                        [controller.horizon=30 ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.base import Controller
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose


class _Timed(Controller):
    """Wraps the controller and keeps the wall time of each of its calls (one per engine step)."""

    def __init__(self, ctrl):
        self.ctrl, self.name, self.t = ctrl, ctrl.name, []

    def bind_plant(self, p):
        self.ctrl.bind_plant(p)

    def bind_disturbance(self, xi):
        self.ctrl.bind_disturbance(xi)

    def reset(self, n):
        self.ctrl.reset(n)

    def run_stats(self):
        return self.ctrl.run_stats()

    def __call__(self, x):
        t = time.perf_counter()
        u = self.ctrl(x)
        self.t.append(time.perf_counter() - t)
        return u


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scenario", default="paper", choices=["paper", "no_zdot"])
    ap.add_argument("--controllers", default="mpc,mpc_hybrid")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. controller.horizon=30")
    a = ap.parse_args()
    register_configs()
    runs = np.arange(a.runs)
    print(f"seed 1000, runs 0..{a.runs - 1}, scenario {a.scenario}, one run per chunk; overrides {a.overrides}")
    print("| controller | build s | solves | failed | mean ms/solve | median | p95 | worst | ms/step | s/run |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in a.controllers.split(","):
        cfg = compose([f"controller={name}", *a.overrides])
        sc = variant(scenario_from_cfg(cfg), a.scenario)
        t = time.perf_counter()
        ctrl = controller_from_cfg(cfg, sc)
        build = time.perf_counter() - t
        times, fails = [], 0
        wrapped = _Timed(ctrl)
        t = time.perf_counter()
        for i in runs:  # one run per chunk: the per-solve times of each run are kept
            rollout(wrapped, sc, 1000, np.array([i]))
            st = ctrl.run_stats()
            fails += int(st["solver_failures"].sum())
            times.append(ctrl.solve_times.copy())
        total = time.perf_counter() - t
        s = np.concatenate(times) * 1e3
        steps = np.array(wrapped.t) * 1e3
        print(f"| {ctrl.name} | {build:.2f} | {s.size} | {fails} | {s.mean():.1f} | {np.median(s):.1f} | "
              f"{np.percentile(s, 95):.1f} | {s.max():.0f} | {steps.mean():.2f} | {total / a.runs:.2f} |")


if __name__ == "__main__":
    main()
