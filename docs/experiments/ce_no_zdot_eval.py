"""The CE iLQR planner without d_ż (``disturbance=no_zdot``): 1,000 runs of seed 0, paired by run with the laws.

    fipwc mc -c ce_ilqr --runs 1000 --chunk-size 25 disturbance=no_zdot --out outputs/ce_nozd
    fipwc mc -c adaptive_tight --runs 1000 disturbance=no_zdot --out outputs/ce_nozd   (and nonlinear, drift_law)
    python docs/experiments/ce_no_zdot_eval.py outputs/ce_nozd/studies > docs/experiments/ce_no_zdot_eval.log

The clairvoyant bound's per-run rewards are not stored; its mean on these runs, −0.712 (started from the adaptive
law and from ``adaptive_tight``, the better kept; clairvoyant_bound.md), gives the share and the gap as differences
of means, not paired intervals.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from es_residual_eval import boot, rewards

from fipwc_cli.results.store import read_results

BOUND_NO_ZDOT_0_999 = -0.712  # the bound's mean on runs 0-999 of seed 0 without d_ż (clairvoyant_bound.md)
FALL = -10.0  # a run below this lost a link (a held run without d_ż costs well under 1)


def main(studies: Path) -> None:
    [p] = [p for p in studies.iterdir() if p.name.startswith("ce_ilqr-no_zdot-")]
    df = read_results(p).sort_values("run")
    runs = df.run.to_numpy()
    plan = df.reward.to_numpy()
    rows = {"ce_ilqr": plan}
    for name in ("adaptive_tight", "drift_law", "nonlinear"):
        rows[name] = rewards(studies, f"{name}-no_zdot-")[runs]
    print(f"### ce_ilqr without d_ż, runs {runs[0]}-{runs[-1]} of seed 0 ({len(runs)} runs; 95% bootstrap intervals)\n")
    print(f"| row | mean | 95% CI | median | runs below {FALL:g} |")
    print("|---|---:|---:|---:|---:|")
    for name, w in rows.items():
        lo, hi = boot(w)
        print(f"| {name} | {w.mean():.3f} | [{lo:.3f}, {hi:.3f}] | {np.median(w):.4f} | {int((w < FALL).sum())} |")
    print("\n| paired | mean | 95% CI | median | better / worse |")
    print("|---|---:|---:|---:|---:|")
    for name in ("adaptive_tight", "drift_law", "nonlinear"):
        d = plan - rows[name]
        lo, hi = boot(d)
        print(f"| ce_ilqr − {name} | {d.mean():+.3f} | [{lo:+.3f}, {hi:+.3f}] | {np.median(d):+.4f} | "
              f"{int((d > 0).sum())} / {int((d < 0).sum())} |")
    if len(runs) == 1000 and runs[0] == 0:
        n0 = rows["nonlinear"].mean()
        share = ", ".join(f"{k} {100 * (v.mean() - n0) / (BOUND_NO_ZDOT_0_999 - n0):.1f}%" for k, v in rows.items())
        print(f"\nbound {BOUND_NO_ZDOT_0_999} on these runs; share of the bound's gain over the nonlinear law (means): "
              f"{share}; ce_ilqr's gap to the bound {plan.mean() - BOUND_NO_ZDOT_0_999:+.3f}")
    worst = np.argsort(plan)[:5]
    print("worst runs: " + ", ".join(f"run {runs[j]} {plan[j]:.2f} (adaptive_tight {rows['adaptive_tight'][j]:.2f})"
                                     for j in worst))
    print(f"\nsolver: {df.solver_iterations.mean():.0f} accepted iLQR iterations per run; planning "
          f"{df.solve_time_s.mean():.2f} s per run (wall clock, one shared core); failures "
          f"{int(df.solver_failures.sum())}; diverged {int(df.diverged.sum())}; "
          f"saturated {100 * df.saturated_frac.mean():.3f}% of steps; force term (rms_force²) ce_ilqr "
          f"{(df.rms_force ** 2).mean():.3f}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
