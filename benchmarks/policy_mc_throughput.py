"""Policy Monte Carlo throughput, ES generations, the first ``fipwc evaluate`` and training speed, in one run.

* The shipped DDPG policy (a 64·64 actor) in the batch engine: its actor in numpy
  (:mod:`fipwc_cli.controllers.mlp`, the default for small actors) against the same actor in torch,
  measured in the same run (target: >= 1e6 run-steps/s), and each against its bare forward passes on
  batches of the same size (the engine's overhead: features, action map, the step kernel).
* An untrained actor of the paper's size (20 x 256, torch) for comparison.
* One ES generation: 32 perturbations x 200 runs x 1000 steps of the ``agent=es`` MLP (one scenario).
* ``fipwc evaluate shipped:ddpg --runs 10`` in a fresh folder, against the bare imports it needs
  (python -c "import fipwc_cli.cli, stable_baselines3, torch, pandas, hydra"): target <= 3 s after them.
* Training steps per second of the ``ddpg`` preset (a short run after its warm-up).

    python benchmarks/policy_mc_throughput.py [--runs 2000] [--steps 1000] [--paper-steps 10] [--threads 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from fipwc_cli import policy_inputs as feats
from fipwc_cli.builders import policy_from_model
from fipwc_cli.controllers.policy import PolicyController, load_policy_controller, load_sb3_model
from fipwc_cli.controllers.registry import build
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec


def _sc(sim, reward):
    return Scenario(PlantParams(), OUDisturbance(), Uncertainty(), sim, reward)


def _load_policy(path, sim, reward):
    return load_policy_controller(path, sim, reward, build_base=lambda c: build(c, _sc(sim, reward)))


def _from_model(model, sim, reward, source=""):
    return policy_from_model(model, _sc(sim, reward), source)

def measure(ctrl: PolicyController, runs: int, steps: int) -> tuple[float, float]:
    """(seconds of a runs x steps policy study, seconds of the same number of bare forward passes)."""
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=steps * 0.01), RewardSpec())
    rollout(ctrl, sc, 0, np.arange(min(runs, 64)))  # warm-up (numba, torch)
    t0 = time.perf_counter()
    for c0 in range(0, runs, 1000):  # the study's default chunk size
        rollout(ctrl, sc, 0, np.arange(c0, min(c0 + 1000, runs)))
    t_mc = time.perf_counter() - t0
    obs = np.random.default_rng(0).normal(size=(min(runs, 1000), feats.dim(ctrl.features))).astype(np.float32)
    t0 = time.perf_counter()
    for _ in range(steps * -(-runs // 1000)):
        ctrl.actions(obs)
    return t_mc, time.perf_counter() - t0


def es_generation_seconds(pairs: int = 16, runs: int = 200) -> float:
    """One ES generation of the agent=es preset's MLP: 2·pairs candidates x runs x 1000 steps, paper scenario."""
    from fipwc_cli.builders import action_function, scenario_from_cfg
    from fipwc_cli.sim.population import evaluate
    from fipwc_cli.train import es
    from fipwc_cli.validate import compose

    cfg = compose(["agent=es"])
    sc = scenario_from_cfg(cfg)
    shapes = es.layer_shapes(feats.dim(cfg.agent.features), [int(h) for h in cfg.agent.actor_layers])
    theta = es.init_theta(shapes, np.random.default_rng(0))
    cands = theta + 0.02 * np.random.default_rng(1).standard_normal((2 * pairs, theta.size))
    u = action_function(cfg, sc)
    r = np.arange(runs)

    def make(rows):
        return es.PopulationMLP(rows[::runs], shapes, cfg.agent.activation, cfg.agent.features, u, sc.sim.steps, runs)

    evaluate(make, cands[:2], [sc], 1, r[:8])  # warm-up
    t0 = time.perf_counter()
    evaluate(make, cands, [sc], 1, r)
    return time.perf_counter() - t0


def first_evaluate_seconds() -> tuple[float, float]:
    """(wall time of `fipwc evaluate shipped:ddpg --runs 10` in a fresh folder, wall time of its imports)."""
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("fipwc")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([str(exe), "evaluate", "shipped:ddpg", "--runs", "10", "--no-progress"], cwd=d, check=True,
                       stdout=subprocess.DEVNULL)
        t_eval = time.perf_counter() - t0
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import fipwc_cli.cli, stable_baselines3, torch, pandas, hydra"],
                       cwd=d, check=True)
    return t_eval, time.perf_counter() - t0


def paper_sized_actor():
    from fipwc_cli.train.run import make_vec_env
    from fipwc_cli.train.sb3_model import make_model
    from fipwc_cli.validate import compose

    d = tempfile.mkdtemp()
    cfg = compose(["agent=ddpg_paper", f"train.out_dir={d}", "agent.buffer_size=1000"])
    return make_model(cfg, make_vec_env(cfg, __import__("pathlib").Path(d)), None)


def training_speed(steps: int) -> float:
    from fipwc_cli.train.run import make_vec_env
    from fipwc_cli.train.sb3_model import make_model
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
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=1000, help="steps per run for the shipped policy")
    ap.add_argument("--paper-steps", type=int, default=10, help="steps per run for the paper-sized actor")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--train-steps", type=int, default=2000, help="0 skips the training figure")
    a = ap.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    threadpool_limits(1, user_api="blas")  # as fipwc.threads does for every command
    print(f"torch threads: {torch.get_num_threads()}, runs: {a.runs} in chunks of 1000, "
          f"1-min load before: {__import__('os').getloadavg()[0]:.2f}")
    S, R = SimParams(), RewardSpec()
    # As `fipwc mc -c ddpg` gets it: the weights read from the file into numpy, no torch model built.
    fast = _load_policy("shipped:ddpg", S, R)
    rates = {}

    def report(name, ctrl, steps, runs):
        t_mc, t_fwd = measure(ctrl, runs, steps)
        rates[name] = runs * steps / t_mc
        print(f"{name}: MC {rates[name]:,.0f} run-steps/s ({t_mc:.2f} s for {runs} runs x {steps} steps); "
              f"bare forward passes {t_fwd:.2f} s (one thread); engine overhead {100 * (t_mc / t_fwd - 1):.0f}%")

    # numpy first: torch's thread pool, once used, keeps spinning threads that slow what runs after it.
    report("shipped ddpg (64x64), numpy actor", fast, a.steps, a.runs)
    print(f"one ES generation (32 x 200 runs x 1000 steps, agent=es MLP): {es_generation_seconds():.2f} s")
    model, path = load_sb3_model("shipped:ddpg")
    slow = _from_model(model, S, R, str(path))
    slow.mlp = None
    report("shipped ddpg (64x64), torch actor", slow, a.steps, min(a.runs, 1000))
    report("paper-sized actor (20x256), torch", _from_model(paper_sized_actor(), S, R), a.paper_steps,
           a.runs)
    r_np, r_t = rates["shipped ddpg (64x64), numpy actor"], rates["shipped ddpg (64x64), torch actor"]
    print(f"64x64 policy study: numpy {r_np:,.0f} run-steps/s = {r_np / r_t:.1f}x torch (target >= 1,000,000)")
    t_eval, t_imp = first_evaluate_seconds()
    print(f"`fipwc evaluate shipped:ddpg --runs 10`: {t_eval:.2f} s, its imports alone {t_imp:.2f} s -> "
          f"{t_eval - t_imp:.2f} s after the imports (target <= 3 s)")
    if a.train_steps:
        torch.set_num_threads(1)
        print(f"training (ddpg preset, 1 torch thread): {training_speed(a.train_steps):,.0f} steps/s")


if __name__ == "__main__":
    main()
