"""Training throughput of the `agent=ddpg` recipe and of the levers that could make it faster, side by side.

Each variant trains the shipped preset (64 batched envs, a residual on PD, 8 gradient steps of batch 256 per 64
transitions) for the same number of transitions past ``learning_starts`` on one torch thread, and prints the
transitions per second of the whole ``learn()`` and the ratio against the preset measured in the same run:

* ``preset``: the shipped recipe (the baseline);
* ``2x1024``: 2 gradient steps of batch 1024 per 64 transitions (the same samples per transition, fewer, larger
  matrix products);
* ``fused-adam``: the preset with torch's fused Adam (``optimizer_kwargs={"fused": True}``);
* ``1x2048``: 1 gradient step of batch 2048;
* ``4x512``: 4 gradient steps of batch 512 (``-fused``: with fused Adam);
* ``ddpg_fast``: the ``agent=ddpg_fast`` preset as shipped (4 x 512, annealed noise, log-compressed training cost).

Each line also gives the minutes one seed takes at that rate for its preset's ``total_timesteps`` (4 M for
``agent=ddpg``, 1 M for ``agent=ddpg_fast``): the before and after of the faster DDPG recipe, measured in one run.

Throughput only: whether a variant learns as well (validation against PD and the nonlinear law, over seeds) is a
separate question (docs/training.md, "DDPG in 10 minutes"), and a faster recipe is only shipped once it does.

    python benchmarks/train_throughput.py [--transitions 12800] [--variants preset,2x1024]
"""

from __future__ import annotations

import argparse
import time

VARIANTS = {  # name -> (overrides, fused Adam); the first override may pick another agent preset
    "preset": ([], False),
    "2x1024": (["agent.gradient_steps=2", "agent.batch_size=1024"], False),
    "fused-adam": ([], True),
    "1x2048": (["agent.gradient_steps=1", "agent.batch_size=2048"], False),
    "4x512": (["agent.gradient_steps=4", "agent.batch_size=512"], False),
    "4x512-fused": (["agent.gradient_steps=4", "agent.batch_size=512"], True),
    "ddpg_fast": (["agent=ddpg_fast"], False),
}


def measure(overrides: list[str], fused: bool, transitions: int, out: str) -> tuple[float, int]:
    """Transitions per second of ``learn()`` for ``transitions`` past learning_starts (no evaluation inside),
    and the preset's total_timesteps."""
    import torch

    from fipwc_cli.builders import action_function, scenario_from_cfg
    from fipwc_cli.train.sb3_model import make_model
    from fipwc_cli.train.vecenv import TRAIN_STREAM_BASE, FIPWCVecEnv
    from fipwc_cli.validate import compose

    torch.set_num_threads(1)
    agent = [o for o in overrides if o.startswith("agent=")] or ["agent=ddpg"]
    cfg = compose([*agent, f"train.out_dir={out}", "train.tensorboard=false", "agent.learning_starts=1280",
                   *[o for o in overrides if not o.startswith("agent=")]])
    sc = scenario_from_cfg(cfg)
    a = cfg.agent
    env = FIPWCVecEnv(sc, int(cfg.train.n_envs), TRAIN_STREAM_BASE, features=list(a.features),
                      action_fn=action_function(cfg, sc), action_repeat=int(a.aids.action_repeat),
                      reward_scale=float(a.aids.reward_scale), action_penalty=float(a.aids.action_penalty),
                      reward_log=a.aids.get("reward_log"),
                      variants=list(a.scenarios))
    model = make_model(cfg, env, None)
    if fused:  # the same Adam, fused into one kernel per step (SB3 rescales param_groups' lr every update)
        for net in (model.actor, model.critic):
            net.optimizer = torch.optim.Adam(net.parameters(), lr=float(a.learning_rate), fused=True)
    model.learn(total_timesteps=int(a.learning_starts))  # fill the buffer to learning_starts (not timed)
    t0 = time.perf_counter()
    model.learn(total_timesteps=transitions, reset_num_timesteps=False)
    return transitions / (time.perf_counter() - t0), int(a.total_timesteps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--transitions", type=int, default=12_800)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--out", default="/tmp/fipwc-train-throughput")
    args = ap.parse_args()
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    if "preset" not in names:
        names.insert(0, "preset")
    rates = {}
    for n in names:
        rates[n], total = measure(*VARIANTS[n], args.transitions, args.out)
        base = rates["preset"]
        print(f"{n:>11}: {rates[n]:8,.0f} transitions/s  ({rates[n] / base:4.2f}x the preset; "
              f"{total / rates[n] / 60:5.1f} min of learn() for its {total / 1e6:g} M transitions)", flush=True)


if __name__ == "__main__":
    main()
