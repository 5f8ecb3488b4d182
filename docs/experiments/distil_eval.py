"""The anchored DAgger student on seed 0 with d_ż (10,000 runs).

The nets are distil_anchor.py's, chosen on validation seed 10000 (distil_eval.log says which). ``run`` also takes
a rate R [rad/s] in place of ``none``: the planner then takes over each run past it (distil_guard.Rescued, a hybrid);
that was tuned on seed 1003 and not run on seed 0 beyond a 20-run smoke test. Runs are simulated in chunks of 500 (the
student keeps the planner's plan arrays) and their rewards stored (``out``, an .npz of run and reward); ``pair``
reads them with the stored studies of ce_planner_eval.py (``outputs/ce10k/studies``: ce_ilqr, the drift law and the
nonlinear law on the same runs; run i draws the same plant and disturbances in every study, checked here on
runs 0-19 of the drift law, bitwise).

    python docs/experiments/distil_eval.py run /tmp/anc/net_a6.pt 0 0:5000 none /tmp/anc/f0_a.npz    (and 5000:10000)
    python docs/experiments/distil_eval.py pair outputs/ce10k/studies /tmp/anc/f0_a.npz /tmp/anc/f0_b.npz

A NET of the form "a.pt+b.pt+c.pt" is an ensemble (distil_ce.Ensemble: the mean of the nets' forces); the log's last
table is the ensemble of distil_anchor.py's rounds 8-10, the selection on 8,000 validation runs:

    python docs/experiments/distil_eval.py run /tmp/anc/net_a8.pt+/tmp/anc/net_a9.pt+/tmp/anc/net_a10.pt 0 0:5000 none
        /tmp/ens/h0_a.npz   (and 5000:10000; then pair)

That ensemble ships as ``controller=ce_student``, ``fipwc_cli/policies/ce_student/student.npz`` (``distil_ce.py
export``; NET may name it in place of the three paths). It gives the same bits as the nets it was written from:
seed 0's runs 0-19 and 1900-1901 (the worst of runs 0-4999, −2,458.76) reproduce the table's rewards exactly.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch
from ce_planner_eval import BOUND_0_999
from distil_ce import Net, ctrl, engine, runs_of, scenario
from distil_guard import Rescued
from es_residual_eval import boot, rewards

from fipwc_cli.builders import controller_from_cfg
from fipwc_cli.results.store import read_results
from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
__all__ = ["Net"]  # distil_ce's nets were pickled from its __main__: torch.load looks the class up here
CHUNK = 500


def run(net_path: str, seed: int, runs: np.ndarray, rescue: str, out: str) -> None:
    net = engine(net_path)  # the same force in any chunk; "a.pt+b.pt": an ensemble
    got, flagged = [], 0
    t0 = time.process_time()
    for j in range(0, len(runs), CHUNK):
        part = runs[j:j + CHUNK]
        d, sc = ctrl(seed, net, 0.0, plan=False, cls=None if rescue == "none" else Rescued)
        if rescue != "none":
            d.rescue_rate = float(rescue)
        got.append(rollout(d, sc, seed, part).reward)
        flagged += int(d.flag.sum()) if rescue != "none" else 0
    r = np.concatenate(got)
    np.savez(out, run=runs, reward=r, flagged=flagged)
    print(f"{net_path}, fallback {rescue}: seed {seed} runs {runs[0]}-{runs[-1]}: mean {r.mean():.2f}, median "
          f"{np.median(r):.2f}, runs below −1,000 {int((r < -1000).sum())}, runs handed to the planner {flagged}, "
          f"{1000 * (time.process_time() - t0) / len(runs):.1f} ms CPU a run", flush=True)


def pair(studies: Path, files: list[str]) -> None:
    z = [np.load(f) for f in files]
    runs = np.concatenate([a["run"] for a in z])
    s = np.concatenate([a["reward"] for a in z])
    order = np.argsort(runs)
    runs, s = runs[order], s[order]
    flagged = sum(int(a["flagged"]) for a in z)
    [p] = [p for p in studies.iterdir() if p.name.startswith("ce_ilqr-paper-")]
    df = read_results(p).sort_values("run")
    plan = df.reward.to_numpy()[runs]
    drift = rewards(studies, "drift_law-paper-")[runs]
    nl = rewards(studies, "nonlinear-paper-")[runs]
    cfg, sc = scenario(0, "drift_law")
    check = rollout(controller_from_cfg(cfg, sc), sc, 0, np.arange(20)).reward
    print(f"student {files[0]}...: seed 0, {len(runs)} runs ({runs[0]}-{runs[-1]}); runs handed to the planner: "
          f"{flagged}; check: the drift law re-run on runs 0-19 equals its stored study bitwise: "
          f"{bool(np.array_equal(check, rewards(studies, 'drift_law-paper-')[:20]))}\n")
    print("| row | mean | 95% CI | median | runs below −1,000 |")
    print("|---|---:|---:|---:|---:|")
    for name, w in (("student", s), ("ce_ilqr", plan), ("drift law", drift), ("nonlinear law", nl)):
        lo, hi = boot(w)
        print(f"| {name} | {w.mean():.2f} | [{lo:.2f}, {hi:.2f}] | {np.median(w):.2f} | {int((w < -1000).sum())} |")
    print("\n| paired | mean | 95% CI | median | better / worse |")
    print("|---|---:|---:|---:|---:|")
    for name, b in (("student − drift law", drift), ("student − ce_ilqr", plan), ("student − nonlinear law", nl)):
        d = s - b
        lo, hi = boot(d)
        print(f"| {name} | {d.mean():+.2f} | [{lo:+.2f}, {hi:+.2f}] | {np.median(d):+.2f} | "
              f"{int((d > 0).sum())} / {int((d < 0).sum())} |")
    print(f"\ntarget (within 5% of ce_ilqr's mean): ≥ {1.05 * plan.mean():.2f}; student {s.mean():.2f}; student / "
          f"ce_ilqr {s.mean() / plan.mean():.3f}; trimmed of the runs below −1,000, the student's mean is "
          f"{s[s >= -1000].mean():.2f} ({int((s < -1000).sum())} runs left out; not a score, a diagnosis)")
    if runs[0] == 0 and len(runs) >= 1000:
        a = runs < 1000
        s0, n0 = s[a].mean(), nl[a].mean()
        print(f"on runs 0-999 (the bound's): student {s0:.2f}, bound {BOUND_0_999}; share of the bound's gain, "
              f"(row − nonlinear) / (bound − nonlinear): {100 * (s0 - n0) / (BOUND_0_999 - n0):.1f}%")


if __name__ == "__main__":
    cmd, *a = sys.argv[1:]
    if cmd == "run":
        run(a[0], int(a[1]), runs_of(a[2]), a[3], a[4])
    else:
        pair(Path(a[0]), a[1:])
