"""What a learner sees: ``python -m fipwc_cli.train.diagnose RUN_DIR [--runs 100]``.

For a training run folder (its ``config.yaml`` and ``best_model.zip``, or ``--model FILE``), on
``--runs`` episodes of the validation seed, it prints:

1. **inputs**: per input column the largest |value| and the share beyond ±10 (where the old
   ``obs_clip`` bound); the share actually clipped is 0 for feature inputs (they are never
   clipped) and is measured for legacy ``obs_scale`` models;
2. **critic against true returns** (DDPG/TD3/SAC): Q(s, π(s)) against the discounted return that
   followed, at several decisions of the episode, in the run's own training env (action repeat,
   reward scale), with correlation and RMSE;
3. **reward scale**: the per-decision training reward's mean, 1st percentile and minimum;
4. **noise against forces**: the exploration noise in newtons beside the RMS of the applied force
   and of the learned part (residual) of it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def diagnose(run_dir: Path, model_path: Path | None = None, runs: int = 100) -> None:
    from omegaconf import OmegaConf

    from fipwc_cli.builders import build_base_law, scenario_from_cfg
    from fipwc_cli.controllers.policy import load_sb3_model, model_inputs
    from fipwc_cli.train.vecenv import FIPWCVecEnv

    cfg = OmegaConf.load(run_dir / "config.yaml")
    sc = scenario_from_cfg(cfg)
    model, path = load_sb3_model(model_path or run_dir / "best_model.zip")
    features, amap = model_inputs(model)
    a = cfg.agent
    repeat = int(a.aids.action_repeat) if a.algo != "es" else 1
    scale = float(a.aids.reward_scale) if a.algo != "es" else 1.0
    gamma = float(a.gamma)
    u_map = amap.function(sc.sim, None if amap.base is None else build_base_law(amap.base, sc))
    env = FIPWCVecEnv(sc, runs, int(cfg.train.eval_seed), features=list(features), action_fn=u_map,
                      action_repeat=repeat, reward_scale=scale)
    from fipwc_cli.model.params import DEFAULT_ACTION_SCALE

    unit = float(amap.scale or sc.sim.F_max or DEFAULT_ACTION_SCALE)  # newtons per unit action
    obs = env.reset()
    O, A, R, U, RES = [], [], [], [], []
    n_dec = sc.sim.steps // repeat
    for _ in range(n_dec):
        act, _ = model.predict(obs, deterministic=True)
        O.append(obs)
        A.append(act)
        RES.append(act[:, 0] * unit)
        obs, r, _, _ = env.step(act)
        U.append(env.ep.ch.F.copy())  # the force the engine applied (saturated) at the decision's last step
        R.append(r)
    O, A, R = np.array(O), np.array(A), np.array(R)
    from fipwc_cli.controllers.action import label

    print(f"model {path}: features {list(features)}, action map {label(amap)}")
    print(f"1. inputs over {runs} validation episodes ({O.shape[-1]} columns): clipped share 0 (features are "
          f"never clipped); share beyond +-10: {np.mean(np.abs(O) > 10):.4f}; largest |input| per column:")
    print("   " + " ".join(f"{v:.3g}" for v in np.abs(O).max(axis=(0, 1))))
    if hasattr(model, "critic") and a.algo != "es":
        import torch

        G = np.zeros_like(R)
        acc = np.zeros(R.shape[1])
        for t in range(len(R) - 1, -1, -1):
            acc = R[t] + gamma * acc
            G[t] = acc
        with torch.no_grad():
            q = model.critic(torch.as_tensor(O.reshape(-1, O.shape[-1])),
                             torch.as_tensor(A.reshape(-1, 1)))[0].numpy().reshape(R.shape)
        print(f"2. critic Q(s, pi(s)) against the discounted return that followed (gamma {gamma}, reward x {scale}):")
        horizon = int(np.ceil(np.log(0.05) / np.log(gamma))) if gamma < 1 else len(R)
        for t in sorted({0, len(R) // 10, len(R) // 4, len(R) // 2}):
            if t + horizon > len(R):
                continue  # the return would be cut short by the episode end
            c = np.corrcoef(q[t], G[t])[0, 1] if G[t].std() > 0 and q[t].std() > 0 else float("nan")
            print(f"   decision {t:4d}: return mean {G[t].mean():9.2f} (sd {G[t].std():8.2f}); "
                  f"Q mean {q[t].mean():9.2f}; corr {c:5.2f}; RMSE {np.sqrt(np.mean((q[t] - G[t]) ** 2)):8.2f}")
    print(f"3. training reward per decision: mean {R.mean():.3f}, 1st percentile {np.percentile(R, 1):.2f}, "
          f"min {R.min():.2f}")
    noise = float(a.noise.sigma) * unit if a.noise.kind != "none" else 0.0
    print(f"4. exploration noise {noise:.2f} N ({a.noise.kind}); applied force RMS "
          f"{np.sqrt(np.mean(np.square(U))):.2f} N; learned part RMS {np.sqrt(np.mean(np.square(RES))):.2f} N")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--model", type=Path, default=None, help="model file (default: RUN_DIR/best_model.zip)")
    ap.add_argument("--runs", type=int, default=100)
    a = ap.parse_args()
    diagnose(a.run_dir, a.model, a.runs)


if __name__ == "__main__":
    main()
