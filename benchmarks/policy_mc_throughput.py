"""Policy Monte Carlo throughput against bare actor forward passes, and training speed, in one run.

For the shipped DDPG policy and for an untrained actor of the paper's size (20 x 256), prints:

* the policy MC engine's run-steps per second (batch engine, all runs of a chunk in one forward pass);
* the time of the same number of bare actor forward passes on batches of the same size
  (torch.inference_mode, random observations);
* the engine's overhead over the bare forward passes (target: at most 25%).

It also prints training steps per second of the `ddpg` preset (a short run after its warm-up).

    python benchmarks/policy_mc_throughput.py [--runs 10000] [--steps 200] [--paper-steps 20] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from fipwc_cli.controllers.policy import PolicyController, controller_from_model, load_sb3_model
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import Scenario, rollout
from fipwc_cli.transition import RewardSpec


def measure(ctrl: PolicyController, runs: int, steps: int) -> tuple[float, float]:
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=steps * 0.01), RewardSpec())
    rollout(ctrl, sc, 0, np.arange(min(runs, 64)))  # warm-up (numba, torch)
    t0 = time.perf_counter()
    rollout(ctrl, sc, 0, np.arange(runs))
    t_mc = time.perf_counter() - t0
    obs = torch.from_numpy(np.random.default_rng(0).normal(size=(runs, 6)).astype(np.float32))
    with torch.inference_mode():
        ctrl.actor(obs, **ctrl._kw)
        t0 = time.perf_counter()
        for _ in range(steps):
            ctrl.actor(obs, **ctrl._kw)
        t_fwd = time.perf_counter() - t0
    return t_mc, t_fwd


def paper_sized_actor():
    from fipwc_cli.train.presets import make_model
    from fipwc_cli.train.run import make_vec_env
    from fipwc_cli.validate import compose

    d = tempfile.mkdtemp()
    cfg = compose(["agent=ddpg_paper", f"train.out_dir={d}", "agent.buffer_size=1000"])
    return make_model(cfg, make_vec_env(cfg, __import__("pathlib").Path(d)), None)


def training_speed(steps: int) -> float:
    from fipwc_cli.train.presets import make_model
    from fipwc_cli.train.run import make_vec_env
    from fipwc_cli.validate import compose

    d = tempfile.mkdtemp()
    cfg = compose([f"train.out_dir={d}", "agent.learning_starts=500"])
    model = make_model(cfg, make_vec_env(cfg, __import__("pathlib").Path(d)), None)
    model.learn(600)  # warm-up past learning_starts
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=200, help="steps per run for the shipped policy")
    ap.add_argument("--paper-steps", type=int, default=10, help="steps per run for the paper-sized actor")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--train-steps", type=int, default=2000)
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    print(f"torch threads: {torch.get_num_threads()}, runs per batch: {a.runs}")
    model, path = load_sb3_model("shipped:ddpg")
    S, R = SimParams(), RewardSpec()
    cases = [("shipped ddpg policy", controller_from_model(model, S, R, str(path)), a.steps),
             ("paper-sized actor (20x256)", controller_from_model(paper_sized_actor(), S, R), a.paper_steps)]
    for name, ctrl, steps in cases:
        t_mc, t_fwd = measure(ctrl, a.runs, steps)
        print(f"{name}: MC {a.runs * steps / t_mc:,.0f} run-steps/s ({t_mc:.2f} s for {a.runs} runs x {steps} steps); "
              f"bare forward passes {t_fwd:.2f} s; engine overhead {100 * (t_mc / t_fwd - 1):.0f}% (target <= 25%)")
    torch.set_num_threads(1)
    print(f"training (ddpg preset, 1 torch thread): {training_speed(a.train_steps):,.0f} steps/s")


if __name__ == "__main__":
    main()
