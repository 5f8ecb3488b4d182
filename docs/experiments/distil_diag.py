"""Why does the distilled CE iLQR student (distil_ce.py) fit its teacher's labels so poorly? Two causes, separated.

(a) capacity / training length: the 2×256 tanh net, 40 epochs, is too small or trained too briefly;
(b) the labels are no function of the inputs: the planner's force at a state depends on its history (the previous
    plan it warm-starts from, improved by only ``iterations`` = 3 iLQR iterations), which no Markov policy can fit.

Subcommands (run from the repository root; one CPU thread; the rows and nets of distil_ce.py are in ``/tmp/dis``):

``e1 OUT --layers L --width W --epochs E [--batch B] [--lr LR]`` — capacity. Trains distil_ce's net (``--layers 2
--width 256 --epochs 40`` is distil_ce's own ``train``: Adam, lr 1e-3, batch 1024, cosine LR, MSE on F / 20 N,
inputs standardised on the training rows) on the rows of rounds 0-2, but holds out WHOLE RUNS: every 20th run of
each file (runs are recovered from column 17, k / steps, which restarts at each run's start), so the held-out error
is a generalisation error to unseen runs, not to unseen rows of seen runs. Prints the training rows' and the
held-out runs' RMS force error [N], all rows and round 2's rows, overall and by time in the episode.
``--epochs 1`` times an epoch.

``e2 RUNS [--fresh 10,50] [--warm 3,30]`` — are the labels history-dependent? Drives seed 1005's runs RUNS with the
round-2 student (``distil_ce.ctrl(1005, net_r2, beta=0)``: the student drives every step, the teacher re-plans every
10 steps from the student's states, as in distil_ce's collections). At each re-plan step k ≤ 300 (the first 3 s),
before the normal re-plan, the same re-plan problem (same state, same plant estimate, same ŷ) is also solved
  * "fresh": with no previous plan, from the nonlinear law's run on the model, 10 iLQR iterations (the shipped
    ``fresh_iterations``) and then more, up to 50 in all (the solver's μ restarts at 1e-6 after the 10th);
  * "warm": from the previous plan re-tracked from the state, 3 iterations (the shipped ``iterations``) and then
    up to 30 in all;
outside the planner (copies of its arrays; nothing of it is written), and the normal re-plan then runs as always.
At a re-plan step the label is clip(U[k]) (the feedback term is 0 since X[k] = x). Prints RMS(warm − fresh) and
the share of states with |warm − fresh| > 5 N, by time bin, against the labels' RMS, and the plans' costs J (the
model's cost to the episode's end, :func:`fipwc_cli.controllers.ilqr.plan_cost`): which solve is lower and by how
much, and whether the two plans end in the same posture (each link's round(angle / π) at the plan's end; the
second e2 run in the log, which added this, repeats the first's numbers). Checks: the normal re-plan's label
equals the replicated one (warm 3 or fresh 10, whichever it chose) and, with ``--check``, the run's rewards equal
those of the same runs without the diagnosis (bit for bit).

``e3 RUNS [--fresh 10,20]`` — a Markov teacher: the planner with no warm start from its previous plan (every
re-plan is fresh from the law's run on the model, ``fresh_iterations`` = each value given), the teacher driving,
against ``ce_ilqr`` as shipped and the drift law on the same runs of seed 1005.

    python docs/experiments/distil_diag.py e1 /tmp/dis/diag_small.pt --layers 2 --width 256 --epochs 40
    python docs/experiments/distil_diag.py e1 /tmp/dis/diag_big.pt --layers 3 --width 512 --epochs E
    python docs/experiments/distil_diag.py e2 200:240 --check
    python docs/experiments/distil_diag.py e3 200:240

Seeds: 1004 and 1005 (tuning) only. distil_diag.log has the runs' output.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import distil_ce

from fipwc_cli.builders import controller_from_cfg
from fipwc_cli.controllers.ilqr import improve, law_rollout, plan_cost, track
from fipwc_cli.sim.batch import rollout

torch.set_num_threads(1)
ROWS = "/tmp/dis"
FILES = ("rows_r0.npz", "rows_r1.npz", "rows_r2.npz")
Net = distil_ce.Net  # distil_ce's nets were pickled from its __main__: torch.load looks the class up here
BINS = ((0.0, 1.0), (1.0, 3.0), (3.0, 6.0), (6.0, 10.01))


# ---------------------------------------------------------------- E1: capacity, held-out runs


class MLP(torch.nn.Module):
    """distil_ce.Net with ``layers`` hidden tanh layers of ``width``: F / F_max = tanh(net((f − μ) / σ))."""

    def __init__(self, d: int, mu: np.ndarray, sd: np.ndarray, layers: int = 2, width: int = 256) -> None:
        super().__init__()
        self.register_buffer("mu", torch.as_tensor(mu, dtype=torch.float32))
        self.register_buffer("sd", torch.as_tensor(sd, dtype=torch.float32))
        mods, n = [], d
        for _ in range(layers):
            mods += [torch.nn.Linear(n, width), torch.nn.Tanh()]
            n = width
        self.f = torch.nn.Sequential(*mods, torch.nn.Linear(n, 1))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.f((f - self.mu) / self.sd)).squeeze(-1)


def load_rows(every: int = 20):
    """Rows of rounds 0-2 with their file index, run index within the file, and a held-out mask (every
    ``every``-th run of each file, runs 0, 20, 40, ...)."""
    F, U, src, held = [], [], [], []
    for i, name in enumerate(FILES):
        d = np.load(os.path.join(ROWS, name))
        f, u = d["f"], d["u"]
        k = np.rint(f[:, 17] * 1000).astype(np.int64)
        run = np.r_[0, np.cumsum(k[1:] <= k[:-1])]
        F.append(f)
        U.append(u)
        src.append(np.full(len(f), i))
        held.append(run % every == 0)
        print(f"{name}: {len(f)} rows, {run[-1] + 1} runs, {int((run % every == 0).sum())} rows in "
              f"{len(np.unique(run[run % every == 0]))} held-out runs", flush=True)
    return np.concatenate(F), np.concatenate(U), np.concatenate(src), np.concatenate(held)


def table(net, F: np.ndarray, U: np.ndarray, src: np.ndarray, held: np.ndarray) -> None:
    with torch.no_grad():
        e = np.concatenate([20.0 * net(torch.from_numpy(F[j:j + 65536])).numpy() for j in range(0, len(F), 65536)])
    e = e - U
    t = 10.0 * F[:, 17]

    def rms(m):
        return np.sqrt(np.mean(e[m] ** 2))

    def lab(m):
        return np.sqrt(np.mean(U[m] ** 2))

    print("  rows             | train err | held-out err | labels (train / held) | r2 train err | r2 held-out err")
    for name, m in [("all", np.ones(len(F), bool))] + [(f"t in [{a:.0f}, {min(b, 10):.0f}) s", (t >= a) & (t < b))
                                                       for a, b in BINS]:
        r2 = m & (src == 2)
        print(f"  {name:16s} | {rms(m & ~held):7.2f} N | {rms(m & held):10.2f} N | {lab(m & ~held):5.2f} / "
              f"{lab(m & held):5.2f} N     | {rms(r2 & ~held):10.2f} N | {rms(r2 & held):13.2f} N", flush=True)


def e1(out: str, layers: int, width: int, epochs: int, batch: int, lr: float, features=None) -> None:
    """``features``: a map of the stored rows to the net's inputs (distil_history.py adds the run's past)."""
    F, U, src, held = load_rows()
    if features is not None:
        F = features(F)
    tr, val = np.flatnonzero(~held), np.flatnonzero(held)
    mu, sd = F[tr].mean(0), F[tr].std(0) + 1e-6
    Ft, Ut = torch.from_numpy(F), torch.from_numpy((U / 20.0).astype(np.float32))
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = MLP(F.shape[1], mu, sd, layers, width)
    npar = sum(p.numel() for p in net.parameters())
    print(f"e1: {layers}×{width} tanh ({npar} parameters), {epochs} epochs, batch {batch}, lr {lr} cosine; "
          f"{len(tr)} training rows, {len(val)} held-out rows", flush=True)
    t0 = time.process_time()

    def report(ep, epochs, v, labels, cpu):
        if ep == 0 or ep % 10 == 9 or ep == epochs - 1:
            print(f"epoch {ep + 1}: held-out runs' RMS force error {20 * v.pow(2).mean().sqrt():.3f} N, "
                  f"{cpu:.0f} s CPU", flush=True)

    distil_ce.fit_rows(net, Ft, Ut, tr, val, rng, epochs, lr, batch, report)
    torch.save(net, out)
    print(f"{out}: training {time.process_time() - t0:.0f} s CPU", flush=True)
    table(net, F, U, src, held)


# ---------------------------------------------------------------- E2: warm vs fresh labels at the same states


class Diag(distil_ce.Distil):
    """distil_ce's student/teacher, with the re-plan problem also solved warm and fresh at every re-plan ≤ kmax."""

    fresh_its: tuple[int, ...] = (10, 50)
    warm_its: tuple[int, ...] = (3, 30)
    kmax: int = 300
    diag: bool = True
    recs: list

    def _solve(self, i: int, x: np.ndarray, th: np.ndarray, warm: bool, its: tuple[int, ...]):
        """The re-plan of run i at step k from the previous plan (warm) or the law's run (fresh), improved to each
        count in ``its`` in turn: [(label, J, accepted iterations, the plan's end φ, end θ)], or None (no previous
        plan)."""
        k, S = self.k, self.S
        H = S - k
        dt = float(self.sc.sim.dt)
        y = np.array([float(self.obs.y[i]), 0.0, 0.0])
        xi = np.ascontiguousarray(x[i], dtype=np.float64)
        if warm:
            have = min(int(self.end[i]), k + H) - k
            if have < H:
                return None
            U, X, K = self.U[i, k:k + H].copy(), self.X[i, k:k + H + 1].copy(), self.K[i, k:k + H].copy()
            track(xi, U, X, K, th, self.pc, y, self.Fmax)
        else:
            U, X, K = np.empty(H), np.empty((H + 1, 6)), np.zeros((H, 6))
            law_rollout(xi, self.law, th, self.pc, y, self.Fmax, U, X)
        J0 = plan_cost(U, X, self.w, self.fw, dt)
        out, n, done = [], 0, 0
        for m in its:
            if np.isfinite(J0) and m > n:
                _, d = improve(xi, U, X, K, th, self.pc, y, self.w, self.fw, self.Fmax, m - n)
                done += d
            n = m
            J = plan_cost(U, X, self.w, self.fw, dt)
            out.append((float(np.clip(U[0], -self.Fmax, self.Fmax)), float(J), done, float(X[-1, 2]), float(X[-1, 4])))
        return J0, out

    def _replan(self, x: np.ndarray) -> None:
        k = self.k
        rec = None
        if self.diag and k % self.replan == 0 and k <= self.kmax:
            st = {c: v.copy() for c, v in self.stats.items()}
            th = np.ascontiguousarray(self._theta(), dtype=np.float64)  # as _replan's (it counts prior_plans)
            self.stats = st
            rec = {"k": k, "ok": ~self.handed & np.all(np.isfinite(x), 1), "fresh": [], "warm": []}
            for i in range(self.n):
                rec["fresh"].append(self._solve(i, x, th[i], False, self.fresh_its))
                rec["warm"].append(self._solve(i, x, th[i], True, self.warm_its))
        super()._replan(x)
        if rec is not None:
            rec["normal"] = np.clip(self.U[:, k], -self.Fmax, self.Fmax)
            rec["J_normal"] = np.array([plan_cost(self.U[i, k:], self.X[i, k:], self.w, self.fw,
                                                  float(self.sc.sim.dt)) for i in range(self.n)])
            self.recs.append(rec)


def diag_ctrl(seed: int, net, diag: bool) -> tuple[Diag, object]:
    d, sc = distil_ce.ctrl(seed, net, 0.0, True, cls=Diag)
    d.diag, d.recs = diag, []
    return d, sc


def e2(runs: np.ndarray, fresh: tuple[int, ...], warm: tuple[int, ...], check: bool,
       net_path: str = f"{ROWS}/net_r2.pt", seed: int = 1005) -> None:
    net = torch.load(net_path, weights_only=False)
    d, sc = diag_ctrl(seed, net, True)
    d.fresh_its, d.warm_its = fresh, warm
    t0 = time.process_time()
    r = rollout(d, sc, seed, runs).reward
    print(f"e2 seed {seed} runs {runs[0]}-{runs[-1]}, student {net_path} drives, teacher labels; fresh its {fresh}, "
          f"warm its {warm}: student's mean reward {r.mean():.2f} (median {np.median(r):.2f}), "
          f"{time.process_time() - t0:.0f} s CPU", flush=True)
    if check:
        t1 = time.process_time()
        d2, sc2 = diag_ctrl(seed, net, False)
        r2 = rollout(d2, sc2, seed, runs).reward
        print(f"  check: the same runs without the diagnosis: rewards identical (bitwise) "
              f"{bool(np.array_equal(r, r2))}, max |Δ| {np.max(np.abs(r - r2)):.3g}; "
              f"{time.process_time() - t1:.0f} s CPU", flush=True)
    # flatten: one row per (run, re-plan step ≤ kmax) with a previous plan (k > 0) and a live run
    rows = []
    for rec in d.recs:
        for i in range(d.n):
            fr, wa = rec["fresh"][i], rec["warm"][i]
            if not rec["ok"][i] or fr is None:
                continue
            row = {"k": rec["k"], "normal": rec["normal"][i], "Jn": rec["J_normal"][i], "Jlaw0": fr[0]}
            for m, (u, J, dn, pe, te) in zip(fresh, fr[1], strict=True):
                row[f"f{m}"], row[f"Jf{m}"], row[f"nf{m}"], row[f"pf{m}"], row[f"tf{m}"] = u, J, dn, pe, te
            if wa is not None:
                row["Jwarm0"] = wa[0]
                for m, (u, J, dn, pe, te) in zip(warm, wa[1], strict=True):
                    row[f"w{m}"], row[f"Jw{m}"], row[f"nw{m}"], row[f"pw{m}"], row[f"tw{m}"] = u, J, dn, pe, te
            rows.append(row)
    k = np.array([r["k"] for r in rows])
    has_w = np.array(["Jwarm0" in r for r in rows])

    def col(c):
        return np.array([r.get(c, np.nan) for r in rows], dtype=float)

    normal = col("normal")
    # the replicated normal re-plan: warm (shipped iterations) if its start's cost ≤ the law's, else fresh
    chose_warm = has_w & (col("Jwarm0") <= col("Jlaw0"))
    rep = np.where(chose_warm, col(f"w{warm[0]}"), col(f"f{fresh[0]}"))
    print(f"  {len(rows)} (run, re-plan) states at k ≤ {d.kmax}, {int(has_w.sum())} with a previous plan (k > 0); "
          f"the normal re-plan took the previous plan at {chose_warm[has_w].mean():.1%} of those; replicated "
          f"label = normal label: max |Δ| {np.nanmax(np.abs(rep - normal)):.3g} N", flush=True)
    m0 = has_w
    t = k / 100.0
    bins = [("all k in (0, 300]", m0)] + [(f"t in [{a:.0f}, {b:.0f}) s", m0 & (t >= a) & (t < b))
                                          for a, b in ((0, 1), (1, 3))] + [("t = 3 s", m0 & (k == 300))]
    pairs = [(f"w{warm[0]}", f"f{fresh[0]}"), (f"w{warm[0]}", f"f{fresh[-1]}"), (f"f{fresh[0]}", f"f{fresh[-1]}"),
             (f"w{warm[-1]}", f"f{fresh[-1]}"), (f"w{warm[0]}", f"w{warm[-1]}"), ("normal", f"f{fresh[-1]}")]
    print("  label differences [N]: each cell RMS of the difference, median |Δ|, share of states with |Δ| > 5 N; "
          "labels: RMS of the normal label")
    print("  " + f"{'states':18s} {'n':>5s} {'labels':>7s} " + " ".join(f"{a + '−' + b:>17s}" for a, b in pairs))
    for name, m in bins:
        if not m.any():
            continue
        s = []
        for a, b in pairs:
            e = np.abs(col(a)[m] - col(b)[m])
            s.append(f"{np.sqrt(np.mean(e ** 2)):5.2f} {np.median(e):5.2f} {np.mean(e > 5):4.0%}")
        print("  " + f"{name:18s} {int(m.sum()):5d} {np.sqrt(np.mean(normal[m] ** 2)):6.2f} " + " ".join(
            f"{v:>17s}" for v in s), flush=True)
    print("  plan costs J (the model's cost to the episode's end) at the same states, k in (0, 300]:")
    Jn = col("Jn")
    for c in [f"Jw{m}" for m in warm] + [f"Jf{m}" for m in fresh]:
        rel = (col(c)[m0] - Jn[m0]) / np.abs(Jn[m0])
        print(f"    {c:5s}: median J {np.median(col(c)[m0]):9.3f}, mean {np.mean(col(c)[m0]):9.3f}; vs the normal "
              f"plan: median (J − J_normal)/|J_normal| {np.median(rel):+.2%}, lower on {np.mean(rel < -1e-9):.0%}, "
              f"higher on {np.mean(rel > 1e-9):.0%}; accepted iterations (mean) "
              f"{np.mean(col('n' + c[1:])[m0]):.1f}", flush=True)
    for a, b in ((f"Jw{warm[0]}", f"Jf{fresh[0]}"), (f"Jw{warm[-1]}", f"Jf{fresh[-1]}"),
                 (f"Jw{warm[0]}", f"Jf{fresh[-1]}")):
        dJ = col(a)[m0] - col(b)[m0]
        rel = dJ / np.abs(col(b)[m0])
        big = np.abs(col(a[1:])[m0] - col(b[1:])[m0]) > 5

        def q(v):
            return f"{np.median(v):+.3g} (quartiles {np.percentile(v, 25):+.3g}, {np.percentile(v, 75):+.3g})"

        print(f"    {a} vs {b}: {a} lower on {np.mean(dJ < 0):.0%}, equal on {np.mean(dJ == 0):.0%} of states; "
              f"J_a − J_b {q(dJ)}; relative {q(rel)}", flush=True)
        if big.any():
            print(f"      on the {int(big.sum())} states with |Δ label| > 5 N: J_a − J_b {q(dJ[big])}; relative "
                  f"{q(rel[big])}; {a} lower on {np.mean(dJ[big] < 0):.0%}", flush=True)
    postures(col, m0, warm, fresh)


def postures(col, m0, warm: tuple[int, ...], fresh: tuple[int, ...]) -> None:
    """Do two solves that disagree plan different end postures? A link's posture is round(angle / π) at the plan's
    end (0 upright, ±1 hanging on either side, ±2 upright after a full turn): the reward is on raw angles."""
    print("  end postures of the two plans (round(φ_end / π), round(θ_end / π)), k in (0, 300]:")
    for a, b in ((f"w{warm[0]}", f"f{fresh[0]}"), (f"w{warm[-1]}", f"f{fresh[-1]}")):
        same = ((np.rint(col("p" + a) / np.pi) == np.rint(col("p" + b) / np.pi))
                & (np.rint(col("t" + a) / np.pi) == np.rint(col("t" + b) / np.pi)))[m0]
        big = np.abs(col(a) - col(b))[m0] > 5
        up = ((np.rint(col("p" + b) / np.pi) == 0) & (np.rint(col("t" + b) / np.pi) == 0))[m0]
        print(f"    {a} vs {b}: same end posture on {same.mean():.0%} of all states; on the {int(big.sum())} states "
              f"with |Δ label| > 5 N: same posture on {same[big].mean() if big.any() else 0:.0%}; {b} ends with "
              f"both links upright on {up.mean():.0%} of all states", flush=True)


# ---------------------------------------------------------------- E3: a Markov (history-free) teacher


def e3(runs: np.ndarray, fresh: tuple[int, ...], seed: int = 1005) -> None:
    out = {}
    for name in ("drift_law", "ce_ilqr", *(f"markov{m}" for m in fresh)):
        if name.startswith("markov"):  # distil_ce's Markov teacher, driving every step
            c, sc = distil_ce.ctrl(seed, fresh=int(name[6:]))
        else:
            cfg, sc = distil_ce.scenario(seed, name)
            c = controller_from_cfg(cfg, sc)
        t0 = time.process_time()
        out[name] = rollout(c, sc, seed, runs).reward
        s = out[name]
        line = (f"e3 seed {seed} runs {runs[0]}-{runs[-1]} {name:10s}: mean {s.mean():8.2f}, median "
                f"{np.median(s):8.2f}, worst {s.min():9.1f}; {time.process_time() - t0:.0f} s CPU")
        if name != "drift_law":
            dl = out["drift_law"]
            line += (f"; − drift law {np.mean(s - dl):+.2f} ± {1.96 * np.std(s - dl) / np.sqrt(len(runs)):.2f} "
                     f"(median {np.median(s - dl):+.2f}, better on {int((s > dl).sum())}/{len(runs)})")
        if name.startswith("markov"):
            p = out["ce_ilqr"]
            line += f"; − ce_ilqr {np.mean(s - p):+.2f} ± {1.96 * np.std(s - p) / np.sqrt(len(runs)):.2f}"
        print(line, flush=True)


def its_of(s: str) -> tuple[int, ...]:
    return tuple(int(v) for v in s.split(","))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a1 = sub.add_parser("e1")
    a1.add_argument("out")
    a1.add_argument("--layers", type=int, default=3)
    a1.add_argument("--width", type=int, default=512)
    a1.add_argument("--epochs", type=int, default=40)
    a1.add_argument("--batch", type=int, default=1024)
    a1.add_argument("--lr", type=float, default=1e-3)
    a2 = sub.add_parser("e2")
    a2.add_argument("runs")
    a2.add_argument("--fresh", default="10,50")
    a2.add_argument("--warm", default="3,30")
    a2.add_argument("--check", action="store_true")
    a3 = sub.add_parser("e3")
    a3.add_argument("runs")
    a3.add_argument("--fresh", default="10,20")
    a = ap.parse_args()
    if a.cmd == "e1":
        e1(a.out, a.layers, a.width, a.epochs, a.batch, a.lr)
    elif a.cmd == "e2":
        e2(distil_ce.runs_of(a.runs), its_of(a.fresh), its_of(a.warm), a.check)
    else:
        e3(distil_ce.runs_of(a.runs), its_of(a.fresh))
