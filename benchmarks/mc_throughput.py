"""Throughput of the batch Monte Carlo engine, with every baseline measured in the same run.

Prints, for the PD law at the paper's study size (10,000 runs x 1000 steps):

* the fused chunk kernel (the engine's path for linear laws) against the step-by-step path
  (``rollout(..., fused=False)``: one kernel call per step, the engine's path for any other controller)
  and against a plain Python loop over ``gymnasium.make("fipwc/FIPWC-v0")`` (timed on a few runs,
  extrapolated). Targets: >= 5e6 run-steps/s (<= 2 s) on 2 cores; >= 1,000x the Gymnasium loop;
* the whole command ``fipwc mc --runs 10000 --controller pd`` in a fresh folder, start-up included
  (target <= 5 s), and its peak RSS (target < 1 GB);
* the same 10k study while ``--load`` other processes keep the cores busy, as a slowdown ratio
  against the quiet figure (target: about 3x or less).

    python benchmarks/mc_throughput.py [--runs 10000] [--chunk-size 1000] [--gym-runs 3] [--load 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np

import fipwc_cli
from fipwc_cli.controllers.linear import PDGains, pd
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec

BUSY = "import time\nt = time.time() + {s}\nwhile time.time() < t: pass\n"


def default_pd():
    """The shipped PD gains, read from conf/controller/pd.yaml."""

    from omegaconf import OmegaConf

    from fipwc_cli.paths import conf_dir

    g = OmegaConf.load(conf_dir() / "controller" / "pd.yaml").gains
    return pd(PDGains(**{k: float(v) for k, v in g.items()}))


def study_seconds(ctrl, sc, runs: int, chunk: int, fused: bool | None = None) -> float:
    t0 = time.perf_counter()
    for c0 in range(0, runs, chunk):
        rollout(ctrl, sc, 0, np.arange(c0, min(c0 + chunk, runs)), fused=fused)
    return time.perf_counter() - t0


def gym_rate(ctrl, sc, runs: int) -> float:
    env = gym.make(fipwc_cli.ENV_ID)
    t0, n = time.perf_counter(), 0
    for i in range(runs):
        obs, _ = env.reset(seed=0, options={"run": i})
        done = False
        while not done:
            act = np.clip(ctrl(obs[None].astype(float)) / sc.sim.action_scale, -1.0, 1.0).astype(np.float32)
            obs, _, term, trunc, _ = env.step(act)
            n += 1
            done = term or trunc
    return n / (time.perf_counter() - t0)


def command_seconds(runs: int) -> tuple[float, float]:
    """Wall time and peak RSS (MiB) of ``fipwc mc --runs RUNS --controller pd`` run in a fresh folder."""
    exe = Path(sys.executable).with_name("fipwc")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([str(exe), "mc", "--runs", str(runs), "--controller", "pd", "--no-progress"], cwd=d,
                       check=True, stdout=subprocess.DEVNULL)
        t = time.perf_counter() - t0
    return t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # Linux reports KiB


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--chunk-size", type=int, default=1000)
    ap.add_argument("--gym-runs", type=int, default=3)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2, help="busy processes for the under-load figure")
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0: all cores)")
    a = ap.parse_args()
    if a.threads:
        numba.set_num_threads(a.threads)
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(), RewardSpec())
    ctrl = default_pd()
    steps = sc.sim.steps
    rs = a.runs * steps
    for n, fused in ((8, None), (1024, None), (8, False), (1024, False)):
        rollout(ctrl, sc, 0, np.arange(n), fused=fused)  # compile both paths (cached on disk afterwards)

    print(f"cores {os.cpu_count()}, numba threads {numba.get_num_threads()} ({numba.threading_layer()} layer), "
          f"1-min load before: {os.getloadavg()[0]:.2f}")
    t_fused = study_seconds(ctrl, sc, a.runs, a.chunk_size)
    t_step = study_seconds(ctrl, sc, a.runs, a.chunk_size, fused=False)
    r_gym = gym_rate(ctrl, sc, a.gym_runs)
    print(f"fused chunk kernel (PD): {a.runs} runs x {steps} steps in {t_fused:.2f} s = {rs / t_fused:,.0f} "
          f"run-steps/s (target >= 5,000,000, i.e. <= 2 s)")
    print(f"step-by-step path (PD):  {t_step:.2f} s = {rs / t_step:,.0f} run-steps/s -> fused is "
          f"{t_step / t_fused:.1f}x faster")
    print(f"gymnasium loop (PD):     {r_gym:,.0f} run-steps/s ({rs / r_gym / 3600:.2f} h extrapolated) -> fused is "
          f"{rs / t_fused / r_gym:,.0f}x faster (target >= 1,000x)")

    t_cmd, rss = command_seconds(a.runs)
    print(f"`fipwc mc --runs {a.runs} --controller pd`, fresh folder, start-up included: {t_cmd:.2f} s "
          f"(target <= 5 s); peak RSS {rss:,.0f} MiB (target < 1,024 MiB)")

    if a.load > 0:
        with tempfile.TemporaryDirectory() as d:
            script = Path(d) / "busy.py"
            script.write_text(BUSY.format(s=60))
            busy = [subprocess.Popen([sys.executable, str(script)]) for _ in range(a.load)]
            try:
                time.sleep(1.0)
                t_load = study_seconds(ctrl, sc, a.runs, a.chunk_size)
                t_load_step = study_seconds(ctrl, sc, a.runs // 10, a.chunk_size, fused=False) * 10
            finally:
                for p in busy:
                    p.kill()
        print(f"under load ({a.load} busy processes): fused {t_load:.2f} s = {t_load / t_fused:.1f}x the quiet "
              f"figure (target about 3x or less); step-by-step {t_load_step:.1f} s (from {a.runs // 10} runs) = "
              f"{t_load_step / t_step:.1f}x its quiet figure")


if __name__ == "__main__":
    main()
