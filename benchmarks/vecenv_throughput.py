"""Training-env throughput: the batched FIPWCVecEnv against SB3's DummyVecEnv over the Gymnasium env.

Both step the same plant with the same zero action through SB3's VecEnv interface (what an
SB3 learner calls), with the default policy inputs for the batched env. Prints env-steps per
second at N = 1, 64 and 1024 envs and the ratio against the Gymnasium baseline measured in the
same run; also the time of one ES generation of the `agent=es` preset (32 candidates x 100 runs
x 2 scenarios x 1000 steps).

    python benchmarks/vecenv_throughput.py [--seconds 3] [--skip-es]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.train.vecenv import FIPWCVecEnv
from fipwc_cli.transition import RewardSpec

FEATURES = ["state", "angles", "delta", "last_action", "time"]


def rate(env, seconds: float) -> float:
    env.reset()
    a = np.zeros((env.num_envs, 1), dtype=np.float32)
    for _ in range(3):
        env.step(a)  # warm-up (numba compilation is cached)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(a)
        n += env.num_envs
    return n / (time.perf_counter() - t0)


def es_generation_seconds() -> float:
    from fipwc_cli.builders import action_function, scenario_from_cfg
    from fipwc_cli.train import es
    from fipwc_cli.validate import compose

    cfg = compose(["agent=es"])
    s = es.es_settings(cfg)
    sc = scenario_from_cfg(cfg)
    shapes = es.layer_shapes(18, [int(h) for h in cfg.agent.actor_layers])
    theta = es.init_theta(shapes, np.random.default_rng(0))
    cands = theta + 0.1 * np.random.default_rng(1).standard_normal((2 * s["pairs"], theta.size))
    u = action_function(cfg, sc)
    from fipwc_cli.sim.population import evaluate
    from fipwc_cli.sim.scenario import variant

    t0 = time.perf_counter()
    runs = np.arange(s["runs"])
    evaluate(lambda rows: es.PopulationMLP(rows[::len(runs)], shapes, cfg.agent.activation, cfg.agent.features, u,
                                           sc.sim.steps, len(runs)),
             cands, [variant(sc, n) for n in cfg.agent.scenarios], 1, runs)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    ap.add_argument("--skip-es", action="store_true")
    a = ap.parse_args()
    from stable_baselines3.common.vec_env import DummyVecEnv

    from fipwc_cli.env import FIPWCEnv

    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(), RewardSpec())
    base = rate(DummyVecEnv([lambda: FIPWCEnv(sc.plant, sc.disturbance, sc.uncertainty, sc.sim, sc.reward)]),
                a.seconds)
    print(f"baseline: DummyVecEnv over fipwc/FIPWC-v0, 1 env: {base:,.0f} env-steps/s")
    for n in (1, 64, 1024):
        r = rate(FIPWCVecEnv(sc, n, 1, features=FEATURES), a.seconds)
        print(f"FIPWCVecEnv, {n:4d} envs: {r:12,.0f} env-steps/s  ({r / base:7.1f}x the baseline)")
    if not a.skip_es:
        es_generation_seconds()  # compile
        print(f"one ES generation (agent=es preset): {es_generation_seconds():.1f} s")


if __name__ == "__main__":
    main()
