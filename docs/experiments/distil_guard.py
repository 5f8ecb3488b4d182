"""A guard for the distilled student's spins: a link rate above R [rad/s] hands the run to another controller.

The students of distil_ce.py and distil_anchor.py lose 3-13 of 300 runs to spun links (rewards of −1,000 to
−600,000), which rule their means; and some more runs swing the links at 20-35 rad/s without a full turn. A fall
from upright to hanging reaches about 10 rad/s, so a guard above that leaves the falls alone. This scans R on a
tuning seed and prints, per R, the student's score paired with the drift law on the same runs; R is chosen here
and then used on the validation seed. The handover is latched, like the planner's own. It goes to

* ``law``: the drift law (distil_ce.Distil's ``guard``), or
* ``planner``: the CE iLQR planner itself (:class:`Rescued`), which keeps the run's observers (the student is the
  planner without its planning) and from then on re-plans that run, and only that run, from the state it is in.
  The row is then a hybrid, the student with the planner as its fallback, not a learned row.

    python docs/experiments/distil_guard.py law 1003 0:300 /tmp/anc/net_a2.pt 10 15 20 25 30 inf
    python docs/experiments/distil_guard.py planner 1003 0:300 /tmp/anc/net_a3.pt 15 20 25 30
    python docs/experiments/distil_guard.py planner 1003 0:2000 /tmp/anc/net_a5.pt 20 25,1.5     (and inf,1.5; inf)
    python docs/experiments/distil_guard.py tail 1003 0:2000 /tmp/anc/net_a5.pt   (the student's runs below −1,000)
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from distil_ce import Distil, Net, ctrl, forward, past, runs_of, scenario

from fipwc_cli.builders import controller_from_cfg
from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
__all__ = ["Net"]  # distil_ce's nets were pickled from its __main__: torch.load looks the class up here


class Rescued(Distil):
    """The student, and the planner on the runs whose link rates have passed ``rescue_rate`` (module docstring)."""

    rescue_rate: float = 25.0
    rescue_angle: float = np.inf  # rad: also flag a run once a link's raw angle leaves ±this (the reward's own)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.flag = np.zeros(n, dtype=bool)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        u_law = self.observe(x)
        u = self.Fmax * forward(self.net, self.features(x, u_law))
        self.flag |= past(x, self.rescue_rate, self.rescue_angle)
        if self.flag.any():
            u = np.where(self.flag, self.plan_force(x, u_law), u)
        u[self.handed] = u_law[self.handed]
        self.applied(u)
        self.k += 1
        return u

    def _replan(self, x: np.ndarray) -> None:
        """The planner's re-plan of the flagged runs that are due, run on those runs alone: the arrays it reads
        and writes are swapped for their rows, and scattered back."""
        due = np.flatnonzero(self.flag & ((self.k % self.replan == 0) | (self.end <= self.k)))
        if due.size == 0:
            return
        th = self._theta()[due]
        full = (self.n, self.U, self.X, self.K, self.end, self.stats, self.obs.y)
        self.n, self.obs.y = due.size, self.obs.y[due]
        self.U, self.X, self.K, self.end = (a[due] for a in full[1:5])
        self.stats = {c: v[due] for c, v in full[5].items()}
        self._theta = lambda: th  # the plant of each due run, as the full re-plan would choose it
        try:
            super()._replan(x[due])
        finally:
            for a, b in zip(full[1:5], (self.U, self.X, self.K, self.end), strict=True):
                a[due] = b
            for c, v in full[5].items():
                v[due] = self.stats[c]
            self.n, self.U, self.X, self.K, self.end, self.stats, self.obs.y = full
            del self._theta


def scan(fallback: str, seed: int, runs: np.ndarray, net_path: str, specs: list[str]) -> None:
    """``specs``: "R" (a rate [rad/s], inf: none) or, for the planner, "R,A": also an angle A π [rad]."""
    net = torch.load(net_path, weights_only=False)
    cfg, sc = scenario(seed, "drift_law")
    dl = rollout(controller_from_cfg(cfg, sc), sc, seed, runs).reward
    print(f"{fallback} fallback; seed {seed} runs {runs[0]}-{runs[-1]}, {net_path}: drift law {dl.mean():.2f} "
          f"(median {np.median(dl):.2f}, spun {int((dl < -1000).sum())})", flush=True)
    print("  R [rad/s], A [π] | student mean | median | worst | spun (< −1,000) | runs handed over | − drift law: mean "
          "± 95% | median | better on")
    for spec in specs:
        R, A = (float(v) for v in [*spec.split(","), "inf"][:2])
        d, sc = ctrl(seed, net, 0.0, plan=False, cls=Rescued if fallback == "planner" else None)
        if fallback == "planner":
            d.rescue_rate, d.rescue_angle = R, A * np.pi
        else:
            d.guard = None if np.isinf(R) else R
        s = rollout(d, sc, seed, runs).reward
        taken = d.flag if fallback == "planner" else d.handed
        g = s - dl
        print(f"  {R:9g}, {A:5g} | {s.mean():12.2f} | {np.median(s):6.2f} | {s.min():9.1f} | "
              f"{int((s < -1000).sum()):15d} | {int(taken.sum()):16d} | {g.mean():+8.2f} ± "
              f"{1.96 * g.std() / np.sqrt(len(g)):6.2f} | {np.median(g):+6.2f} | "
              f"{int((g > 0).sum())} / {len(g)}", flush=True)


def tail(seed: int, runs: np.ndarray, net_path: str) -> None:
    """The student alone: when each of its runs below −1,000 first passed 15, 20, 25 rad/s and ±1.5π, and how fast the
    links of its other runs get (chunks of 500 runs, trajectories recorded)."""
    net = torch.load(net_path, weights_only=False)
    peak = []

    def first(v: np.ndarray) -> str:
        return f"{0.01 * np.argmax(v):.2f} s" if v.any() else "never"

    for j in range(0, len(runs), 500):
        part = runs[j:j + 500]
        d, sc = ctrl(seed, net, 0.0, plan=False)
        r = rollout(d, sc, seed, part, record=True)
        x = r.trajectory["x"]
        rate = np.maximum(np.abs(x[:, :, 3]), np.abs(x[:, :, 5]))
        ang = np.maximum(np.abs(x[:, :, 2]), np.abs(x[:, :, 4]))
        peak.append(rate.max(1)[r.reward >= -1000])
        for i in np.flatnonzero(r.reward < -1000):
            end = x[i, -1] / np.pi
            print(f"run {part[i]}: {r.reward[i]:.0f}; rate > 15 at {first(rate[i] > 15)}, > 20 at "
                  f"{first(rate[i] > 20)}, > 25 at {first(rate[i] > 25)}; angle > 1.5π at "
                  f"{first(ang[i] > 1.5 * np.pi)}; peak rate {rate[i].max():.1f} rad/s; final φ {end[2]:+.2f}π, "
                  f"θ {end[4]:+.2f}π; cart max |z| {r.max_abs_z[i]:.1f} m", flush=True)
    p = np.concatenate(peak)
    print(f"the other {len(p)} runs: peak link rate median {np.median(p):.1f}, 99th percentile "
          f"{np.percentile(p, 99):.1f}, max {p.max():.1f} rad/s; {np.mean(p > 20):.1%} of them pass 20 rad/s",
          flush=True)


if __name__ == "__main__":
    if sys.argv[1] == "tail":
        tail(int(sys.argv[2]), runs_of(sys.argv[3]), sys.argv[4])
        sys.exit()
    scan(sys.argv[1], int(sys.argv[2]), runs_of(sys.argv[3]), sys.argv[4], sys.argv[5:])
