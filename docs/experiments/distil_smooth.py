"""Is the teacher's force a smooth function of the state? Re-plans from slightly perturbed states (with d_ż).

distil_diag.py's E2 measured several local optima at one state, reached from different warm starts. Whether the
chosen optimum also changes between *nearby* states, with the same history, decides whether a regressor can
fit the labels at all. Here, at every re-plan of the first ``kmax`` steps, the teacher's re-plan is solved again
from the measured state with φ̇ moved by +δ [rad/s], with everything else the same (the previous plan, the model,
ŷ, the warm-start rule), and the label (the re-plan's first force F_k) compared with the normal one. A smooth
teacher moves its force by about its own feedback, K_k · δx, from the normal plan: the *excess*
|ΔF − K_k δx| measures how far the force is from a smooth function at that scale. δ is set against the φ̇
channel's OU noise, whose stationary std is 0.0039 rad/s: every step's state is that uncertain.

Teachers: ``ce`` (the planner's own re-plan: the previous plan or the law's run, whichever starts cheaper) and
``anchored`` (distil_anchor.py's: from the student's run on the model). The runs are driven by the student
``net`` (every step), as in distil_diag.py's E2; seed 1005 (tuning), runs as given. Only the probes' re-plans are
extra: the run is the student's, and the normal labels are the teacher's own (``check``: every label equals a run's
without probes, bitwise).

    python docs/experiments/distil_smooth.py ce 1005 0:40 /tmp/dis/net_r2.pt 300 check
    python docs/experiments/distil_smooth.py anchored 1005 0:40 /tmp/dis/net_r2.pt 300
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from distil_anchor import Anchored
from distil_ce import Distil, Net, ctrl, runs_of

from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
__all__ = ["Net"]  # distil_ce's nets were pickled from its __main__: torch.load looks the class up here
DELTAS = (1e-4, 1e-3, 1e-2, 1e-1)
"""The perturbations of φ̇ [rad/s]: 1/40, 1/4, 2.5 and 25 times its OU channel's stationary std."""


class Probe:
    """A mixin before a teacher class: before each normal re-plan at 0 < k ≤ kmax, the same re-plan from each
    perturbed state, its first force recorded and its plan discarded."""

    kmax = 300

    def reset(self, n: int) -> None:
        super().reset(n)
        self.recs = []

    def _replan(self, x: np.ndarray) -> None:
        k = self.k
        if not (0 < k <= self.kmax):
            return super()._replan(x)
        saved = [a.copy() for a in (self.U, self.X, self.K, self.end)]
        stats = {c: v.copy() for c, v in self.stats.items()}
        probes = []
        for d in DELTAS:
            xp = x.copy()
            xp[:, 3] += d
            super()._replan(xp)
            probes.append(self.U[:, k].copy())
            self.U[:], self.X[:], self.K[:], self.end[:] = saved
        self.stats = stats
        super()._replan(x)
        self.recs.append({"k": k, "F": self.U[:, k].copy(), "Kphidot": self.K[:, k, 3].copy(),
                          "probes": probes, "ok": ~self.handed & np.all(np.isfinite(x), 1)})


def run(teacher: str, seed: int, runs: np.ndarray, net_path: str, kmax: int, check: bool = False) -> None:
    net = torch.load(net_path, weights_only=False)
    base = Anchored if teacher == "anchored" else Distil
    cls = type(f"Probe{base.__name__}", (Probe, base), {})
    d, sc = ctrl(seed, net, 0.0, cls=cls)
    if teacher == "anchored":
        d.anchor, d.anchor_iterations = net, 10
    d.kmax = kmax
    t0 = time.process_time()
    r = rollout(d, sc, seed, runs).reward
    print(f"{teacher} teacher, seed {seed} runs {runs[0]}-{runs[-1]} driven by {net_path}; re-plans at 0 < k ≤ "
          f"{kmax}: reward {r.mean():.2f} (median {np.median(r):.2f}), {time.process_time() - t0:.0f} s CPU",
          flush=True)
    if check:
        d2, sc2 = ctrl(seed, net, 0.0, cls=base)
        if teacher == "anchored":
            d2.anchor, d2.anchor_iterations = net, 10
        rollout(d2, sc2, seed, runs)
        same = np.array_equal(np.stack(d.rows_u), np.stack(d2.rows_u))
        print(f"  check: every label equals the run's without probes (bitwise): {same}", flush=True)
    k = np.concatenate([np.full(d.n, rec["k"]) for rec in d.recs])
    ok = np.concatenate([rec["ok"] for rec in d.recs])
    F = np.concatenate([rec["F"] for rec in d.recs])
    Kd = np.concatenate([rec["Kphidot"] for rec in d.recs])
    print(f"  {int(ok.sum())} (run, re-plan) states; |F| RMS {np.sqrt(np.mean(F[ok] ** 2)):.2f} N; the normal "
          f"plan's feedback on φ̇, |K_φ̇| median {np.median(np.abs(Kd[ok])):.1f} N·s/rad")
    print("  δ [rad/s]   states (t)   RMS |ΔF| [N]  RMS excess |ΔF − K δ| [N]  share excess > 1 N   > 5 N")
    for j, dlt in enumerate(DELTAS):
        P = np.concatenate([rec["probes"][j] for rec in d.recs])
        ex = np.abs(P - F - Kd * dlt)
        for name, m in (("0-1 s", ok & (k <= 100)), ("1-3 s", ok & (k > 100))):
            if m.any():
                print(f"  {dlt:8.0e}   {name:>9s} {int(m.sum()):5d} {np.sqrt(np.mean((P - F)[m] ** 2)):9.3f} "
                      f"{np.sqrt(np.mean(ex[m] ** 2)):18.3f} {np.mean(ex[m] > 1):16.1%} {np.mean(ex[m] > 5):8.1%}",
                      flush=True)


if __name__ == "__main__":
    teacher, seed, runs, net_path, kmax = sys.argv[1:6]
    run(teacher, int(seed), runs_of(runs), net_path, int(kmax), check=sys.argv[6:] == ["check"])
