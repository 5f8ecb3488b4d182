"""Golden numbers: the exact mean reward of a study per controller and scenario (200 runs; the MPC rows,
which cost seconds per run, on their first few runs: :data:`RUNS_OF`).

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
GAIN_PATH = Path(__file__).with_name("lqr_gain.json")
CONTROLLERS = ("zero", "pd", "lqr", "nonlinear", "adaptive", "ddpg", "best", "memory", "mpc", "mpc_hybrid",
               "mpc_oracle")
SCENARIOS = ("paper", "no_zdot")
RUNS = 200
RUNS_OF = {"mpc": 3, "mpc_hybrid": 3, "mpc_oracle": 3}
"""Run counts other than :data:`RUNS` (an MPC run costs seconds)."""
SEED = 0
GAIN_DIGITS = 9
"""The LQR row simulates its gain rounded to this many significant digits. Its study mean is chaotic in the
gain (a relative change of 1e-15 moves the 200-run mean by 2%: most runs fall), and the gain's last bits
depend on the CPU's LAPACK kernel (OpenBLAS picks one per processor; its Prescott kernel moves them by 2e-12
and the 200-run mean by 0.5%). Rounded, the gain is the same under OpenBLAS's Prescott, Haswell, SkylakeX and
Zen kernels, so the simulation is pinned bit for bit; :func:`design_gain` pins the design to ``rtol`` 1e-9."""


def compute() -> dict[str, float]:
    return {f"{c}/{s}": compute_one(c, s) for c in CONTROLLERS for s in SCENARIOS}


def compute_one(c: str, s: str) -> float:
    """The golden mean of controller preset ``c`` in scenario ``s``."""
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.validate import compose

    cfg = compose([f"controller={c}", f"disturbance={s}", f"seed={SEED}"])
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    if c == "lqr":
        ctrl = type(ctrl)(rounded(ctrl.K), ctrl.name)
    return float(rollout(ctrl, sc, SEED, np.arange(RUNS_OF.get(c, RUNS))).reward.mean())


def rounded(K: np.ndarray) -> np.ndarray:
    """``K`` to :data:`GAIN_DIGITS` significant digits."""
    return np.array([float(f"{k:.{GAIN_DIGITS}g}") for k in np.ravel(K)]).reshape(np.shape(K))


def design_gain() -> list[float]:
    """The shipped LQR's gain K (6,) on the nominal plant, as designed on this machine."""
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.validate import compose

    cfg = compose(["controller=lqr"])
    return [float(k) for k in controller_from_cfg(cfg, scenario_from_cfg(cfg)).K]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--update", action="store_true", help="rewrite goldens.json with the current numbers")
    a = ap.parse_args()
    now = compute()
    if a.update:
        PATH.write_text(json.dumps(now, indent=2, sort_keys=True) + "\n")
        GAIN_PATH.write_text(json.dumps(design_gain()) + "\n")
        print(f"wrote {PATH}")
    for k, v in now.items():
        print(f"{k:20s} {v!r}")


if __name__ == "__main__":
    main()
