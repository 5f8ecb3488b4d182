"""Throughput of controller=adaptive in the batch engine, against the nonlinear law measured in the same process.

Both controllers run the same runs of the default scenario (disturbance=paper, F_max 20 N, 10 s episodes) through
the step-by-step engine (fipwc_cli.sim.batch.rollout) in chunks of --chunk runs; the first chunk of each is run
once beforehand so numba compilation is not timed. It prints run-steps per second, the time a 10,000-run study
would take at that rate, and the ratio to the nonlinear law. Use one thread for figures comparable with the log
(NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 ...).

    python benchmarks/adaptive_throughput.py [--runs 2000] [--chunk 1000] [--scenario paper|no_zdot]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
import yaml

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.adaptive import build_adaptive
from fipwc_cli.paths import conf_dir
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose


def timed(ctrl, sc, runs: np.ndarray, chunk: int) -> float:
    t = time.perf_counter()
    for i in range(0, len(runs), chunk):
        rollout(ctrl, sc, 0, runs[i:i + chunk])
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--scenario", default="paper", choices=["paper", "no_zdot"])
    a = ap.parse_args()
    register_configs()
    cfg = compose(["controller=nonlinear"])
    sc = variant(scenario_from_cfg(cfg), a.scenario)
    nl = controller_from_cfg(cfg, sc)
    conf = yaml.safe_load((conf_dir() / "controller" / "adaptive.yaml").read_text())
    conf.pop("defaults", None)  # the config group's schema entry (Hydra drops it when it composes)
    ad = build_adaptive(conf, sc)
    runs = np.arange(a.runs)
    warm = runs[: min(a.chunk, 50)]
    rollout(ad, sc, 0, warm)  # compile
    rollout(nl, sc, 0, warm)
    steps = sc.sim.steps * a.runs
    print(f"scenario {a.scenario}, {a.runs} runs x {sc.sim.steps} steps in chunks of {a.chunk}, "
          f"numba threads {numba.get_num_threads()}")
    t_nl = timed(nl, sc, runs, a.chunk)
    t_ad = timed(ad, sc, runs, a.chunk)
    for name, t in (("nonlinear", t_nl), ("adaptive", t_ad)):
        print(f"{name:10s} {t:7.2f} s  {steps / t / 1e6:6.3f} M run-steps/s  "
              f"10,000-run study ≈ {t * 10000 / a.runs:6.1f} s")
    print(f"adaptive / nonlinear time ratio: {t_ad / t_nl:.1f}x")


if __name__ == "__main__":
    main()
