"""Throughput of the batch Monte Carlo engine against a plain Gymnasium loop, measured in one run.

Prints run-steps per second of the PD MC engine at 10,000 runs x 1000 steps (the
paper's study size), and of a Python loop stepping ``gymnasium.make("fipwc/FIPWC-v0")``
one run at a time with the same PD law (timed on a few runs, extrapolated), and the ratio.

    python benchmarks/mc_throughput.py [--runs 10000] [--chunk-size 1000] [--gym-runs 3]
"""

from __future__ import annotations

import argparse
import resource
import time

import gymnasium as gym
import numba
import numpy as np

import fipwc_cli
from fipwc_cli.controllers import PredictorAdapter
from fipwc_cli.controllers.linear import PDGains, pd
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import Scenario, rollout
from fipwc_cli.transition import RewardSpec


def default_pd():
    """The shipped PD gains, read from conf/controller/pd.yaml."""

    from omegaconf import OmegaConf

    from fipwc_cli.paths import conf_dir

    g = OmegaConf.load(conf_dir() / "controller" / "pd.yaml").gains
    return pd(PDGains(**{k: float(v) for k, v in g.items()}))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--chunk-size", type=int, default=1000)
    ap.add_argument("--gym-runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all cores)")
    a = ap.parse_args()
    if a.threads:
        numba.set_num_threads(a.threads)
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(), RewardSpec())
    ctrl = default_pd()
    steps = sc.sim.steps

    rollout(ctrl, sc, 0, np.arange(8))  # compile the numba kernels (cached on disk after the first run)
    rollout(ctrl, sc, 0, np.arange(1024))  # and the parallel one (batches of >= 512 runs)
    t0 = time.perf_counter()
    for c0 in range(0, a.runs, a.chunk_size):
        rollout(ctrl, sc, 0, np.arange(c0, min(c0 + a.chunk_size, a.runs)))
    t_batch = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB
    rate_batch = a.runs * steps / t_batch

    env = gym.make(fipwc_cli.ENV_ID)
    policy = PredictorAdapter(ctrl, sc.sim.F_max)
    t0 = time.perf_counter()
    n_steps = 0
    for i in range(a.gym_runs):
        obs, _ = env.reset(seed=0, options={"run": i})
        done = False
        while not done:
            act, _ = policy.predict(obs)
            obs, _, term, trunc, _ = env.step(act)
            n_steps += 1
            done = term or trunc
    t_gym = time.perf_counter() - t0
    rate_gym = n_steps / t_gym

    print(f"batch MC engine (PD): {a.runs} runs x {steps} steps in {t_batch:.1f} s "
          f"= {rate_batch:,.0f} run-steps/s (chunk size {a.chunk_size}, numba threads {numba.get_num_threads()}, "
          f"peak RSS of the process {peak / 2**20:,.0f} MiB)")
    print(f"gymnasium loop (PD):  {n_steps} run-steps in {t_gym:.2f} s = {rate_gym:,.0f} run-steps/s "
          f"-> {a.runs * steps / rate_gym / 3600:.2f} h extrapolated for {a.runs} runs")
    print(f"speed-up: {rate_batch / rate_gym:.0f}x")


if __name__ == "__main__":
    main()
