"""Golden numbers: the exact mean reward of a 200-run study per controller and scenario.

Any change to the physics, a config value, the random streams or a shipped policy changes at least one
of these means, and ``tests/test_goldens.py`` fails. After a *deliberate* change, regenerate them with

    python -m tests.golden.goldens --update

and commit ``tests/golden/goldens.json`` together with the change, saying why the numbers moved.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

PATH = Path(__file__).with_name("goldens.json")
CONTROLLERS = ("zero", "pd", "lqr", "nonlinear", "ddpg", "best")
SCENARIOS = ("paper", "no_zdot")
RUNS = 200
SEED = 0


def compute() -> dict[str, float]:
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.validate import compose

    out = {}
    for c in CONTROLLERS:
        for s in SCENARIOS:
            cfg = compose([f"controller={c}", f"disturbance={s}", f"seed={SEED}"])
            sc = scenario_from_cfg(cfg)
            r = rollout(controller_from_cfg(cfg, sc), sc, SEED, np.arange(RUNS)).reward
            out[f"{c}/{s}"] = float(r.mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--update", action="store_true", help="rewrite goldens.json with the current numbers")
    a = ap.parse_args()
    now = compute()
    if a.update:
        PATH.write_text(json.dumps(now, indent=2, sort_keys=True) + "\n")
        print(f"wrote {PATH}")
    for k, v in now.items():
        print(f"{k:20s} {v!r}")


if __name__ == "__main__":
    main()
