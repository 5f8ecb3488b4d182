"""A teacher anchored on the student: DAgger whose labels are the student's own plan, improved (with d_ż).

distil_diag.py's E2 found that at one state the CE planner has several local optima and reaches the one its warm
start leads to, so its labels depend on its history, which the student cannot see. Here every re-plan starts from
the *student's* closed-loop run on the model (the planner's model: the re-plan's plant estimate, ż's sample held at
the observer's ŷ, the other channels at 0) from the measured state to the episode's end, and improves it by
``iterations`` iLQR iterations (:func:`fipwc_cli.controllers.ilqr.improve`). The label is then a function of the
state, the observers and the student: the nearest optimum downhill of what the student would do (the idea of
guided policy search and of policy-warm-started MPC). A student fine-tuned on these labels moves towards its own
improvement, and the next round's teacher starts from it.

On the model run the student sees what it would see: the drift law (its observer, coasting reference and moving
averages, deep-copied at the re-plan) is stepped on the model's states and forces, so its ŷ, β̂ and force evolve as
they would if the model were the plant; the plant estimate is the re-plan's, held. Every other part of the step is
``distil_ce.Distil``'s (the planner's observers, model choice and latched handover; labels on every step; the
student drives a share 1 − beta of the steps).

Seeds: rows on tuning seeds 1004/1005, scores on validation seed 10000 (``distil_ce.py score``). Seed 0 is not used.

    python docs/experiments/distil_anchor.py teach 1005 0:40 10 /tmp/dis/net_r2.pt
        (the anchored teacher drives every step, anchored on distil_ce.py's round-2 net, against that net alone,
        the planner and the drift law)

DAgger, five rounds, each collection split in two halves over two cores (``collect SEED RUNS BETA ITERATIONS OUT
NET``: NET drives a share 1 − BETA of the steps and anchors every label), each net fine-tuned from the last on all
anchored rows so far (``tune OUT NET ROWS...``: 20 epochs, lr 3e-4, 5% of rows held out) and scored with
``distil_ce.py score 10000 0:300 NET``:

    round 1: collect 1004 0:150 0.5 10 rows_a1.npz net_r2.pt;      tune net_a1.pt net_r2.pt rows_a1
    round 2: collect 1005 0:150 0.3 10 rows_a2.npz net_a1.pt;      tune net_a2.pt net_a1.pt rows_a1-a2
    round 3: collect 1004 300:450 0.2 10 rows_a3.npz net_a2.pt;    tune net_a3.pt net_a2.pt rows_a1-a3
    round 4: collect 1005 150:300 0.1 10 rows_a4.npz net_a3.pt;    tune net_a4.pt net_a3.pt rows_a1-a4
    round 5: collect 1004 450:600 0.0 10 rows_a5.npz net_a4.pt;    tune net_a5.pt net_a4.pt rows_a1-a5

A sixth round aims at the tail: the 16 runs of tuning seed 1003 (0-1999) that net_a5 leaves below −1,000 (listed
by distil_guard.py's ``tail``; their rows count five times in the fine-tune) and 134 runs of seed 1005:

    round 6: collect 1003 300,420,725,771,885,941,964,1120,1166,1177,1220,1227,1312,1472,1707,1937 0.0 10 rows_a6t.npz
             net_a5.pt; collect 1005 300:434 0.0 10 rows_a6.npz net_a5.pt (two halves);
             tune net_a6.pt net_a5.pt rows_a1-a5 rows_a6 "rows_a6t.npz*5"

(its collect line prints the list's first and last run as a range). Rounds 5 and 6 were then compared on 2,000
validation runs, ``distil_eval.py run NET 10000 0:2000 none OUT``. Round 7 aims at round 6's tail the same way:

    round 7: collect 1002 150,182,222,230,867,1732,1768,1920 0.0 10 rows_a7t.npz net_a6.pt (distil_guard.py's tail
             of net_a6 on seed 1002, 0-1999); collect 1004 600:740 0.0 10 rows_a7.npz net_a6.pt (two halves);
             tune net_a7.pt net_a6.pt rows_a1-a6 "rows_a6t.npz*5" rows_a7 "rows_a7t.npz*5";
             distil_eval.py run net_a7.pt 10000 0:1000 (and 1000:2000) none OUT

Round 8 aims wider: net_a7 is run on 10,000 tuning runs (``distil_eval.py run net_a7.pt 1000 0:5000 none OUT``, and
seed 1001), and the teacher collects on the 24 runs below −1,000 (rows ×5), the 75 in [−1,000, −500) (rows ×2) and 80
runs of seed 1005 (434:514); net_a8 is fine-tuned from net_a7 on all rows so far, tails ×5 (net_a8w: ×10 and ×4).
The collections came after the mend of ``track`` (above), so they reproduce bit for bit.

    round 8: collect 1000 26,244,...,4716 0.0 10 rows_a8t0.npz net_a7.pt (and seed 1001: rows_a8t1; the near runs:
             rows_a8n0, rows_a8n1); collect 1005 434:514 0.0 10 rows_a8.npz net_a7.pt (two halves);
             tune net_a8.pt net_a7.pt rows_a1-a8 "rows_a6t.npz*5" "rows_a7t.npz*5" "rows_a8t*.npz*5" "rows_a8n*.npz*2"

Rounds 9 and 10 repeat round 8 from the last net: round 9 on net_a8's tail of seeds 1000 and 1001 (runs 5000-9999)
with 80 runs of seed 1004 (740:820), round 10 on net_a9's tail of seeds 1002 and 1003 (runs 2000-6999) with 80 runs
of seed 1005 (514:594), each fine-tuned on all rows so far (tails ×5, near ×2). The log lists every round's runs.
Rounds 8-10 (and the ensemble of 8-10, ``distil_eval.py run net_a8.pt+net_a9.pt+net_a10.pt ...``) are compared on
8,000 validation runs (seed 10000, 0-7999); the best mean there is the selection scored on seed 0.

distil_anchor.log has the teach line, the ten rounds' output and the validations; about 115 CPU-minutes to round 7,
22-24 more for each of rounds 8-10 (search, collection and fine-tune; the log's CPU seconds). The rows and nets are not
stored (``/tmp/anc``).
"""

from __future__ import annotations

import copy
import sys
import time

import numpy as np
import torch
from distil_ce import Distil, Net, ctrl, fit_rows, forward, inputs, load_rows, runs_of, scenario

from fipwc_cli.builders import controller_from_cfg
from fipwc_cli.controllers.ilqr import improve, plan_cost, track
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.transition import saturate

torch.set_num_threads(1)
__all__ = ["Net"]  # distil_ce's nets were pickled from its __main__: torch.load looks the class up here


class Anchored(Distil):
    """:class:`distil_ce.Distil` whose re-plans start from ``anchor``'s run on the model (module docstring)."""

    anchor = None
    anchor_iterations: int = 10

    def student_run(self, x: np.ndarray, th: np.ndarray, H: int) -> np.ndarray:
        """(n, H) the anchor net's forces on its closed-loop run on the model from ``x`` over H steps."""
        n, dt = self.n, float(self.sc.sim.dt)
        law = copy.deepcopy(self.obs)  # after observe(x): its state at this step
        y = np.asarray(self.obs.y, dtype=float).copy()
        p = self.sc.plant.replace(**{nm: np.ascontiguousarray(th[:, j]) for j, nm in enumerate(UNCERTAIN)})
        U = np.empty((n, H))
        xc, Fprev, u_law = x.copy(), self.Fprev.copy(), self.u_law_now.copy()
        for j in range(H):
            f = inputs(xc, law.estimates(), th, (self.k + j) / self.S, Fprev, u_law)
            u = self.Fmax * forward(self.anchor, f)
            U[:, j] = u
            law.applied(u)
            Fprev = saturate(u, None if np.isinf(self.Fmax) else self.Fmax)  # as CEPlanner.applied
            xc = rk4_step(xc, Fprev, p, dt)
            xc[:, 1] += y
            if j + 1 < H:
                u_law = np.asarray(law(xc), dtype=float)
        return U

    def observe(self, x: np.ndarray) -> np.ndarray:
        self.u_law_now = super().observe(x)
        return self.u_law_now

    def _replan(self, x: np.ndarray) -> None:
        if self.anchor is None:
            return super()._replan(x)
        k, S, dt = self.k, self.S, float(self.sc.sim.dt)
        H = S - k
        th = np.ascontiguousarray(self._theta(), dtype=np.float64)
        Us = self.student_run(x, th, H)
        for i in range(self.n):
            t0 = time.perf_counter()
            y = np.array([float(self.obs.y[i]), 0.0, 0.0])
            xi = np.ascontiguousarray(x[i], dtype=np.float64)
            # The open-loop re-roll on the exact model step. track reads X before it writes it (K (x − X) with
            # K = 0), so X must start finite: from np.empty, garbage inf or NaN failed the re-plan at random.
            U, X, K = np.ascontiguousarray(Us[i]), np.zeros((H + 1, 6)), np.zeros((H, 6))
            track(xi, U, X, K, th[i], self.pc, y, self.Fmax)
            J, done = plan_cost(U, X, self.w, self.fw, dt), 0
            if np.isfinite(J):
                J, done = improve(xi, U, X, K, th[i], self.pc, y, self.w, self.fw, self.Fmax, self.anchor_iterations)
            if not (np.isfinite(J) and np.all(np.isfinite(U)) and np.all(np.isfinite(K))
                    and np.all(np.isfinite(X[:-1]))):
                U, X, K, done = np.full(H, np.nan), np.zeros((H + 1, 6)), np.zeros((H, 6)), 0
                self.stats["solver_failures"][i] += 1
            self.U[i, k:], self.X[i, k:], self.K[i, k:] = U, X, K
            self.end[i] = S
            self.stats["solver_iterations"][i] += done
            self.stats["replans"][i] += 1
            self.stats["solve_time_s"][i] += time.perf_counter() - t0


def anchored(seed: int, anchor_path: str, iterations: int, net_path: str | None = None, beta: float = 1.0):
    anchor = torch.load(anchor_path, weights_only=False)
    net = torch.load(net_path, weights_only=False) if net_path else None
    d, sc = ctrl(seed, net, beta, cls=Anchored)
    d.anchor, d.anchor_iterations = anchor, int(iterations)
    return d, sc


def teach(seed: int, runs: np.ndarray, iterations: int, anchor_path: str) -> None:
    """The anchored teacher driving every step, against the student alone, the planner and the drift law."""
    d, sc = anchored(seed, anchor_path, iterations)
    t0 = time.process_time()
    a = rollout(d, sc, seed, runs).reward
    cpu = (time.process_time() - t0) / len(runs)
    rows = {"anchored teacher": a}
    d, sc = ctrl(seed, torch.load(anchor_path, weights_only=False), 0.0, plan=False)
    rows["anchor net alone"] = rollout(d, sc, seed, runs).reward
    d, sc = ctrl(seed)
    rows["ce_ilqr"] = rollout(d, sc, seed, runs).reward
    cfg, sc2 = scenario(seed, "drift_law")
    dl = rollout(controller_from_cfg(cfg, sc2), sc2, seed, runs).reward
    print(f"seed {seed} runs {runs[0]}-{runs[-1]}, anchor {anchor_path}, {iterations} iterations a re-plan "
          f"({cpu:.1f} s CPU a run); drift law {dl.mean():.2f}", flush=True)
    for name, r in rows.items():
        g = r - dl
        print(f"  {name}: {r.mean():.2f} (median {np.median(r):.2f}); − drift law {g.mean():+.2f} ± "
              f"{1.96 * g.std() / np.sqrt(len(g)):.2f}, median {np.median(g):+.2f}", flush=True)


def collect(seed: int, runs: np.ndarray, beta: float, iterations: int, out: str, net_path: str) -> None:
    """DAgger rows: the student ``net_path`` drives a share 1 − beta of the steps and anchors every label."""
    d, sc = anchored(seed, net_path, iterations, net_path, beta)
    t0 = time.process_time()
    r = rollout(d, sc, seed, runs)
    F, U, A = np.stack(d.rows_f, 1), np.stack(d.rows_u, 1), np.stack(d.rows_alive, 1)
    np.savez_compressed(out, f=F[A], u=U[A])
    print(f"collect seed {seed} runs {runs[0]}-{runs[-1]} beta {beta} (anchored on {net_path}, {iterations} "
          f"iterations): mean reward {r.reward.mean():.2f} (median {np.median(r.reward):.2f}), {A.sum()} rows, "
          f"{time.process_time() - t0:.0f} s CPU", flush=True)


def tune(out: str, net_path: str, files: list[str], epochs: int = 20, lr: float = 3e-4, seed: int = 0) -> None:
    """Fine-tune the anchor net on anchored rows (its standardisation kept), 5% of rows held out; ``seed`` keys the
    held-out split, the shuffles and torch's (a training replicate changes it; rounds 1-10 used 0)."""
    net = torch.load(net_path, weights_only=False)
    F, U = load_rows(files)  # "rows.npz*5": 5 copies
    U = U / 20.0
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(F))
    nval = len(F) // 20
    Ft, Ut = torch.from_numpy(F), torch.from_numpy(U.astype(np.float32))
    with torch.no_grad():
        v = net(Ft[idx[:nval]]) - Ut[idx[:nval]]
    print(f"tune {net_path} on {len(F)} rows: held-out RMS error before {20 * v.pow(2).mean().sqrt():.3f} N",
          flush=True)
    torch.manual_seed(seed)
    fit_rows(net, Ft, Ut, idx[nval:], idx[:nval], rng, epochs, lr)
    torch.save(net, out)


if __name__ == "__main__":
    cmd, *a = sys.argv[1:]
    if cmd == "teach":
        teach(int(a[0]), runs_of(a[1]), int(a[2]), a[3])
    elif cmd == "collect":
        collect(int(a[0]), runs_of(a[1]), float(a[2]), int(a[3]), a[4], a[5])
    else:  # tune OUT NET ROWS... [seed=N]
        seed = [int(v[5:]) for v in a if v.startswith("seed=")]
        tune(a[0], a[1], [v for v in a[2:] if not v.startswith("seed=")], seed=seed[0] if seed else 0)
