"""Where agent=es_drift acts: its cost by term against the drift law's (runs 0-999 of seed 0, with d_ż), and how
much force its residual adds (runs 0-199: RMS of the policy's force minus the drift law's on the same run).

    python docs/experiments/es_drift_terms.py > docs/experiments/es_drift_terms.log   (about 1 min on one core)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

sys.path.insert(0, str(Path(__file__).resolve().parent))
from clairvoyant_terms import TERMS, terms  # the same split as the bound's

SEEDS = range(5)


def policy(s: int) -> str:
    return f"controller.path=docs/seed_runs/es_drift-seed{s}/best_model.zip"


def forces(overrides: list[str], runs: np.ndarray) -> np.ndarray:
    cfg = compose(["disturbance=paper", *overrides])
    sc = scenario_from_cfg(cfg)
    return rollout(controller_from_cfg(cfg, sc), sc, 0, runs, record=True).trajectory["force"]


def main() -> None:
    runs = np.arange(1000)
    rows = [("drift law", terms("drift_law", "paper", runs))]
    rows += [(f"es_drift seed {s}", terms("policy", "paper", runs, (policy(s),))) for s in SEEDS]
    print("### Cost per run by term, runs 0-999 of seed 0, with d_ż\n")
    print("| row | " + " | ".join(TERMS) + " | F | total | RMS F [N] | saturated % |")
    print("|---" * 11 + "|")
    for name, t in rows:
        print(f"| {name} | " + " | ".join(f"{t[k]:.2f}" for k in (*TERMS, "F", "total")) +
              f" | {t['rms F']:.2f} | {t['saturated %']:.2f} |")
    few = np.arange(200)
    law = forces(["controller=drift_law"], few)
    rms = np.sqrt((law ** 2).mean())
    print(f"\n### The residual's force, runs 0-199 (the drift law's own RMS force: {rms:.2f} N)\n")
    print("| seed | RMS(F − F_law), whole run [N] | first 0.5 s [N] |\n|---:|---:|---:|")
    for s in SEEDS:
        d = forces(["controller=policy", policy(s)], few) - law
        print(f"| {s} | {np.sqrt((d ** 2).mean()):.3f} | {np.sqrt((d[:, :50] ** 2).mean()):.3f} |")


if __name__ == "__main__":
    main()
