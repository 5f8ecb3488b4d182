"""The MPC's solve time under other solver set-ups, against today's (sqpmethod + qrqp, the presets) on the same runs.

Candidates (each a change of the preset's controller node; ``--candidates`` picks them):

* ``default``: the preset as it is (the baseline; always measured);
* ``jit``: ``controller.jit=true``, the same SQP with the NLP's functions compiled to C (fipwc_cli/controllers/
  mpc_jit.py; the compile is a one-off, cached, and timed separately as the build);
* ``fatrop``: ``controller.solver=fatrop`` (a structure-exploiting interior point for OCPs, the NLP in its stage
  order, structure_detection auto), ``solver_options`` its defaults; ``fatrop_jit`` the same compiled;
* ``ipopt``: ``controller.solver=ipopt`` with its defaults (warm-started multipliers); ``ipopt_jit`` compiled.

Each run of held-out seed 1000 (never the evaluation seed 0) is simulated by every candidate in turn, the order
rotated from run to run, so machine load falls on all alike; the figures are per-solve wall times (CASADI's solver
call, as the controller records it), failed solves, and each run's reward and forces against the baseline's
(max |Δreward| and whether every force is the same bits). Ratios are the baseline's time over the candidate's.
One thread for figures comparable with the log (NUMBA_NUM_THREADS=1 ...).

    python benchmarks/mpc_solvers.py [--runs 3] [--controllers mpc,mpc_hybrid] [--candidates default,jit,fatrop]
                                     [--scenario paper|no_zdot] [controller.horizon=30 ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from omegaconf import OmegaConf

from fipwc_cli.builders import scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.mpc import build_mpc
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose

CANDIDATES = {
    "default": {},
    "jit": {"jit": True},
    "fatrop": {"solver": "fatrop", "solver_options": {}},
    "fatrop_jit": {"solver": "fatrop", "solver_options": {}, "jit": True},
    "ipopt": {"solver": "ipopt", "solver_options": {}},
    "ipopt_jit": {"solver": "ipopt", "solver_options": {}, "jit": True},
}


def _build(node: dict, change: dict, sc):
    t = time.perf_counter()
    ctrl = build_mpc({**node, **change}, sc)
    return ctrl, time.perf_counter() - t


def measure(name: str, cands: list[str], runs: int, scenario: str, overrides: list[str]) -> dict:
    """Every candidate on runs 0..runs−1 of seed 1000, interleaved: per candidate its build time, whether it
    compiled, per-solve times [s], failures, and per-run rewards and forces."""
    cfg = compose([f"controller={name}", *overrides])
    sc = variant(scenario_from_cfg(cfg), scenario)
    node = OmegaConf.to_container(cfg.controller, resolve=True)
    out = {}
    for c in cands:
        ctrl, secs = _build(node, CANDIDATES[c], sc)
        out[c] = {"ctrl": ctrl, "build": secs, "compiled": ctrl.problem.compiled, "times": [], "fails": 0,
                  "reward": [], "force": []}
    for i in range(runs):
        k = i % len(cands)
        for c in cands[k:] + cands[:k]:  # rotate the order from run to run
            o = out[c]
            r = rollout(o["ctrl"], sc, 1000, np.array([i]), record=True)
            o["times"].append(o["ctrl"].solve_times.copy())
            o["fails"] += int(r.solver_failures.sum())
            o["reward"].append(float(r.reward[0]))
            o["force"].append(r.trajectory["force"])
    return out


def report(name: str, out: dict) -> None:
    base = out["default"]
    b = np.concatenate(base["times"]) * 1e3
    print(f"\n{name}: {len(base['reward'])} runs, default build {base['build']:.2f} s")
    print("| candidate | build s | compiled | solves | failed | mean ms | median | p95 | worst | × mean | × median "
          "| max abs Δreward | same bits |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for c, o in out.items():
        s = np.concatenate(o["times"]) * 1e3
        dr = max(abs(x - y) for x, y in zip(o["reward"], base["reward"], strict=True))
        same = all(np.array_equal(x, y) for x, y in zip(o["force"], base["force"], strict=True))
        print(f"| {c} | {o['build']:.1f} | {'yes' if o['compiled'] else '-'} | {s.size} | {o['fails']} | "
              f"{s.mean():.2f} | {np.median(s):.2f} | {np.percentile(s, 95):.2f} | {s.max():.1f} | "
              f"{b.mean() / s.mean():.2f} | {np.median(b) / np.median(s):.2f} | {dr:.3g} | {'yes' if same else 'no'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scenario", default="paper", choices=["paper", "no_zdot"])
    ap.add_argument("--controllers", default="mpc,mpc_hybrid")
    ap.add_argument("--candidates", default="default,jit,fatrop")
    ap.add_argument("overrides", nargs="*", help="extra Hydra overrides, e.g. controller.horizon=30")
    a = ap.parse_args()
    cands = ["default"] + [c for c in a.candidates.split(",") if c != "default"]
    unknown = set(cands) - set(CANDIDATES)
    if unknown:
        ap.error(f"unknown candidate(s) {sorted(unknown)}; choose from {sorted(CANDIDATES)}")
    register_configs()
    print(f"seed 1000, runs 0..{a.runs - 1}, scenario {a.scenario}, candidates {cands}; overrides {a.overrides}; "
          f"load {open('/proc/loadavg').read().split()[:3]}")
    for name in a.controllers.split(","):
        report(name, measure(name, cands, a.runs, a.scenario, a.overrides))


if __name__ == "__main__":
    main()
