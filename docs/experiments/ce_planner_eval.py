"""The CE iLQR planner's row on seed 0 with d_ż, paired with the drift law and the nonlinear law, against the bound.

Reads the planner's, the drift law's and the nonlinear law's studies of the same runs of seed 0 (run i draws the
same plant and disturbances in every study, so rows pair by run):

    fipwc mc -c ce_ilqr --runs 2000 --chunk-size 25 mc.shards=2 mc.shard=0 disturbance=paper --out outputs/ce2 &
    fipwc mc -c ce_ilqr --runs 2000 --chunk-size 25 mc.shards=2 mc.shard=1 disturbance=paper --out outputs/ce2
    fipwc mc -c drift_law --runs 2000 disturbance=paper --out outputs/ce2      (and -c nonlinear)
    python docs/experiments/ce_planner_eval.py outputs/ce2/studies > docs/experiments/ce_planner_eval.log

The bound's per-run rewards are not stored; its mean on runs 0-999 of seed 0 with d_ż, −171.93, is its 1,000-run
study's (clairvoyant_bound.md), so its share and gap below are of means on the same runs, not paired intervals.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from es_residual_eval import boot, rewards

from fipwc_cli.results.store import read_results

BOUND_0_999 = -171.93  # the clairvoyant bound's mean on runs 0-999 of seed 0 with d_ż (its 1,000-run study)


def main(studies: Path) -> None:
    [p] = [p for p in studies.iterdir() if p.name.startswith("ce_ilqr-paper-")]
    df = read_results(p).sort_values("run")
    runs = df.run.to_numpy()
    plan = df.reward.to_numpy()
    drift = rewards(studies, "drift_law-paper-")[runs]
    nl = rewards(studies, "nonlinear-paper-")[runs]
    n = len(runs)
    print(f"### ce_ilqr with d_ż, runs {runs[0]}-{runs[-1]} of seed 0 ({n} runs; 95% bootstrap intervals)\n")
    print("| row | mean | 95% CI | median |")
    print("|---|---:|---:|---:|")
    for name, w in (("ce_ilqr", plan), ("drift law", drift), ("nonlinear law", nl)):
        print(f"| {name} | {w.mean():.2f} | [{boot(w)[0]:.2f}, {boot(w)[1]:.2f}] | {np.median(w):.2f} |")
    print("\n| paired | mean | 95% CI | median | better / worse |")
    print("|---|---:|---:|---:|---:|")
    for name, b in (("ce_ilqr − drift law", drift), ("ce_ilqr − nonlinear law", nl)):
        d = plan - b
        print(f"| {name} | {d.mean():+.2f} | [{boot(d)[0]:+.2f}, {boot(d)[1]:+.2f}] | {np.median(d):+.2f} | "
              f"{int((d > 0).sum())} / {int((d < 0).sum())} |")
    if n >= 1000 and runs[0] == 0:
        a = runs < 1000  # the bound's runs
        p0, d0, n0 = plan[a].mean(), drift[a].mean(), nl[a].mean()
        print(f"\non runs 0-999 (the bound's): ce_ilqr {p0:.2f}, drift law {d0:.2f}, nonlinear law {n0:.2f}, "
              f"bound {BOUND_0_999}; share of the bound's gain, (row − nonlinear) / (bound − nonlinear): ce_ilqr "
              f"{100 * (p0 - n0) / (BOUND_0_999 - n0):.1f}%, drift law {100 * (d0 - n0) / (BOUND_0_999 - n0):.1f}%; "
              f"gap to the bound (means) {p0 - BOUND_0_999:+.2f} per run")
    if n > 2000 and runs[0] == 0:
        fresh(df, studies, runs, plan, drift)
    print(f"\nsolver: {df.solver_iterations.mean():.0f} accepted iLQR iterations per run "
          f"(min {df.solver_iterations.min()}, max {df.solver_iterations.max()}); planning "
          f"{df.solve_time_s.mean():.2f} s per run (median {df.solve_time_s.median():.2f}, max "
          f"{df.solve_time_s.max():.1f}; wall clock, one shared core); failures {int(df.solver_failures.sum())}; "
          f"diverged {int(df.diverged.sum())}; saturated {100 * df.saturated_frac.mean():.2f}% of steps")


def fresh(df, studies: Path, runs: np.ndarray, plan: np.ndarray, drift: np.ndarray) -> None:
    """Runs 2,000 on, which no earlier study of the planner ran, and the force term of every row."""
    b = runs >= 2000
    d = plan[b] - drift[b]
    print(f"\nruns 2000-{runs[-1]} (never run by the planner's earlier studies, {int(b.sum())} runs): ce_ilqr "
          f"{plan[b].mean():.2f} [{boot(plan[b])[0]:.2f}, {boot(plan[b])[1]:.2f}], drift law {drift[b].mean():.2f}; "
          f"paired {d.mean():+.2f} [{boot(d)[0]:+.2f}, {boot(d)[1]:+.2f}]")
    # The force term of the reward is dt · 0.1 · Σ F² = 0.1 · 10 s · rms² = rms_force² per run.
    terms = {"ce_ilqr": df.rms_force.to_numpy() ** 2}
    for name, prefix in (("drift law", "drift_law-paper-"), ("nonlinear law", "nonlinear-paper-")):
        [p] = [p for p in studies.iterdir() if p.name.startswith(prefix)]
        terms[name] = read_results(p).sort_values("run").rms_force.to_numpy()[runs] ** 2
    print("force term per run (0.1 · dt · Σ F² = rms_force²): "
          + ", ".join(f"{k} {v.mean():.2f}" for k, v in terms.items()))
    worst = np.argsort(plan)[:3]
    print("worst runs: " + ", ".join(f"run {runs[j]} {plan[j]:.1f} (drift law {drift[j]:.1f})" for j in worst))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
