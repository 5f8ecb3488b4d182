"""Training replicates of the anchored student's last stage (rounds 8-10 from round 7's net), with d_ż.

The shipped student (``controller=ce_student``) is the ensemble of one training run's rounds 8-10. Each replicate
re-runs those three rounds from the same round-7 net (distil_anchor.py's rounds 1-7 are shared) with another
fine-tune seed (``distil_anchor.py tune ... seed=N``: the held-out split, the shuffles and torch's seed) and searches
on tuning runs no earlier round used (run indices 10,000-29,999 of seeds 1000-1005, where rounds 1-10 used
0-9,999). The recipe was fixed before any replicate was scored: the ensemble of its three rounds, exported with
``distil_ce.py export`` and scored by ``fipwc mc -c ce_student controller.path=...`` on validation seed 10000
(runs 0-7,999) and on 10,000 runs of seed 0. ``distil_replicate.sh`` runs one replicate; ``pick`` is its tail
search's rule (every run below −1,000, and every run in [−1,000, −500)):

    python docs/experiments/distil_replicates.py pick SEARCH.npz OUT_PREFIX
    python docs/experiments/distil_replicates.py table outputs/ce10k/studies outputs/rep/studies

``table`` prints each training run's validation and seed-0 rows, paired with ce_ilqr on the same runs, and the share
of the bound's gain on runs 0-999 (distil_replicates.log).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from ce_planner_eval import BOUND_0_999
from es_residual_eval import boot

from fipwc_cli.results.store import read_results


def pick(search: str, prefix: str) -> None:
    d = np.load(search)
    r, w = d["run"], d["reward"]
    t, n = r[w < -1000], r[(w >= -1000) & (w < -500)]
    Path(prefix + "_t.txt").write_text(",".join(map(str, t)))
    Path(prefix + "_n.txt").write_text(",".join(map(str, n)))
    print(f"{search}: {len(r)} runs, mean {w.mean():.2f}, {len(t)} below -1,000, {len(n)} in [-1,000, -500)",
          flush=True)


def rewards(folder: Path) -> tuple[int, np.ndarray]:
    df = read_results(folder).sort_values("run")
    assert np.array_equal(df.run.to_numpy(), np.arange(len(df))), folder
    return int(df.seed.iloc[0]), df.reward.to_numpy()


def table(stored: Path, replicates: Path) -> None:
    """Rows of the shipped student (``stored``: its seed-0 study beside ce_ilqr's and the nonlinear law's) and of
    every replicate study under ``replicates`` (labels ce_student_<name>; validation and seed 0)."""
    _, plan = rewards(next(stored.glob("ce_ilqr-paper-*")))
    _, nl = rewards(next(stored.glob("nonlinear-paper-*")))
    rows = {"shipped (fine-tune seed 0)": {0: rewards(next(stored.glob("ce_student-paper-*")))[1]}}
    for p in sorted(replicates.glob("ce_student_*-paper-*")):
        seed, w = rewards(p)
        rows.setdefault(p.name.split("-")[0], {})[seed] = w
    print(f"ce_ilqr on seed 0: {plan.mean():.2f}; the learned target (within 5%): ≥ {1.05 * plan.mean():.2f}\n")
    print("| training run | validation mean (seed 10000, 0-7,999) | median | < −1,000 | seed 0 mean [95% CI] | median "
          "| < −1,000 | min | / ce_ilqr | − ce_ilqr, paired [95% CI] | bound's gain, runs 0-999 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, by in rows.items():
        v = by.get(10000)
        # the shipped ensemble's validation row is distil_anchor.log's (distil_eval.py, the runs of its selection)
        val = (f"{v.mean():.2f} | {np.median(v):.2f} | {int((v < -1000).sum())}" if v is not None else
               "−215.98 (distil_anchor.log) | −204.05 | 9")
        s = by[0]
        lo, hi = boot(s)
        d = s - plan
        dlo, dhi = boot(d)
        share = (s[:1000].mean() - nl[:1000].mean()) / (BOUND_0_999 - nl[:1000].mean())
        print(f"| {name} | {val} | {s.mean():.2f} [{lo:.2f}, {hi:.2f}] | {np.median(s):.2f} | "
              f"{int((s < -1000).sum())} | {s.min():.1f} | {s.mean() / plan.mean():.3f} | {d.mean():+.2f} "
              f"[{dlo:+.2f}, {dhi:+.2f}] | {100 * share:.1f}% |")
    means = np.array([by[0].mean() for by in rows.values()])
    print(f"\nseed 0 over {len(means)} training runs: mean of means {means.mean():.2f}, range "
          f"[{means.min():.2f}, {means.max():.2f}]")


if __name__ == "__main__":
    cmd, *a = sys.argv[1:]
    if cmd == "pick":
        pick(a[0], a[1])
    else:
        table(Path(a[0]), Path(a[1]))
