"""Can the CE iLQR planner be distilled into a network that runs at the engine's speed? (DAgger, with d_ż)

The student keeps everything of ``controller=ce_ilqr`` but the planning: the drift law's observer (ŷ, β̂), the
adaptive filter with the planner's clip and model choice, and its latched handover to the drift law. In place of
the iLQR, an MLP maps the inputs below to the force, F = F_max · tanh(net(f)). The teacher's label at a state is the
planner's force there: its plan's feed-forward plus its time-varying feedback, re-planned every 10 steps from the
state the run is really in (the student's, in DAgger rounds), so the labels are the planner's own decisions in
the states the student visits.

Inputs f (standardised on the training rows): z, ż, φ, φ̇, θ, θ̇ (raw angles: the reward is on raw angles), sin and
cos of both angles, ŷ [m/s], β̂ [N·s/m], the plant estimate the planner would use (k1, k2, b1, b2, b3), k / steps,
the force applied last step [N] and the drift law's force now [N].

Seeds: rows are collected on tuning seeds 1004 and 1005; the student is scored on validation seed 10000 against
the drift law on the same runs (and against the planner, given a fourth argument; not run for the log). Seed 0 is
not used here.

    python docs/experiments/distil_ce.py collect 1004 0:300 1.0 rows_r0.npz            (round 0: the teacher drives)
    python docs/experiments/distil_ce.py train net_r0.pt rows_r0.npz
    python docs/experiments/distil_ce.py collect 1005 0:200 0.5 rows_r1.npz net_r0.pt  (round 1: the student drives
    python docs/experiments/distil_ce.py train net_r1.pt rows_r0.npz rows_r1.npz         half the steps)
    python docs/experiments/distil_ce.py collect 1004 300:450 0.2 rows_r2.npz net_r1.pt (round 2: 80%)
    python docs/experiments/distil_ce.py train net_r2.pt rows_r0.npz rows_r1.npz rows_r2.npz
    python docs/experiments/distil_ce.py score 10000 0:300 net_r2.pt                    (and net_r0.pt, net_r1.pt)
    python docs/experiments/distil_ce.py fit net_r2.pt rows_r2.npz                      (the fit, by time)
    python docs/experiments/distil_ce.py train-phase net_r2p.pt rows_r0.npz rows_r1.npz rows_r2.npz
    python docs/experiments/distil_ce.py fit net_r2p.pt rows_r2.npz    (a check: the inputs and k mod 10)
    python docs/experiments/distil_ce.py export NET+NET+NET OUT.npz    (nets as one .npz, without torch's pickles)

The Markov teacher (``fresh=N`` after a collect's arguments; distil_diag.py's e3): every re-plan starts from the
law's run on the model with N iterations, never from the previous plan, so a label depends on the present state
and the last re-plan's, not on older plans. distil_markov.log has the same three rounds with ``fresh=20`` (150 runs
a round: seed 1004 runs 0:150, seed 1005 runs 0:150, seed 1004 runs 300:450).

distil_ce.log has these runs' output, in this order (the collections' lines, then each net's score after its
round's collection, then three fits); ce_planner.md discusses it. The rows and nets are not stored.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.ce_planner import CEPlanner
from fipwc_cli.controllers.ce_student import StudentNets, inputs, load_nets  # the shipped student's: one copy
from fipwc_cli.controllers.mlp import MLP
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

torch.set_num_threads(1)


def scenario(seed: int, controller: str = "ce_ilqr"):
    register_configs()
    cfg = compose([f"controller={controller}", "disturbance=paper", f"seed={seed}"])
    sc = scenario_from_cfg(cfg)
    return cfg, sc


class Net(torch.nn.Module):
    def __init__(self, d: int, mu: np.ndarray, sd: np.ndarray, hidden: int = 256) -> None:
        super().__init__()
        self.register_buffer("mu", torch.as_tensor(mu, dtype=torch.float32))
        self.register_buffer("sd", torch.as_tensor(sd, dtype=torch.float32))
        self.f = torch.nn.Sequential(torch.nn.Linear(d, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, hidden),
                                     torch.nn.Tanh(), torch.nn.Linear(hidden, 1))

    def forward(self, f: torch.Tensor) -> torch.Tensor:  # normalised force in (−1, 1)
        return torch.tanh(self.f((squash(f, getattr(self, "scale", None)) - self.mu) / self.sd)).squeeze(-1)


def squash(f, s):
    """``f`` with the columns where ``s`` > 0 compressed, s·asinh(f / s): linear within ±s, logarithmic past it
    (distil_refit.py), so a cart 50 m out or a link 10 rad off is not 30 standard deviations from the rows' mean.
    ``s`` is a net's ``scale`` (a tensor, or an array for NumPy ``f``); None (distil_ce.py's and distil_anchor.py's
    nets have no scale) leaves ``f`` unchanged."""
    if s is None:
        return f
    lib = torch if isinstance(f, torch.Tensor) else np
    on = s > 0
    safe = lib.where(on, s, lib.ones_like(s))
    return lib.where(on, safe * lib.arcsinh(f / safe), f)


class EngineNet:
    """A :class:`Net` evaluated as the engine evaluates trained policies (:class:`fipwc_cli.controllers.mlp.MLP`:
    float64, in zero-padded blocks), so a run's force does not depend on how many runs share the call. torch's
    float32 products are blocked by the batch's shape: with it, run 300 of seed 1003 scored −3,577 in a chunk of 500
    runs and −9,144 in a chunk of 6 (a spun run, where the rounding grows)."""

    def __init__(self, net: Net) -> None:
        lin = [m for m in net.f if isinstance(m, torch.nn.Linear)]
        scale = getattr(net, "scale", None)
        self.scale = None if scale is None else scale.double().numpy()  # for :func:`squash`
        self.mu, self.sd = net.mu.double().numpy(), net.sd.double().numpy()
        self.mlp = MLP([(m.weight.detach().double().numpy().T[None], m.bias.detach().double().numpy()[None])
                        for m in lin], "tanh")

    def __call__(self, f: np.ndarray) -> np.ndarray:  # normalised force in (−1, 1)
        return self.mlp.actions((squash(f.astype(np.float64), self.scale) - self.mu) / self.sd)


class Ensemble:
    """Several :class:`EngineNet` s as one student: the mean of their normalised forces, F = F_max · mean_i
    tanh(net_i(f)) (distil_refit.log for rounds 5-7, distil_anchor.log for rounds 8-10). Each member is evaluated as
    the engine would, so the mean is chunk-invariant too."""

    def __init__(self, nets: list[EngineNet]) -> None:
        self.nets = nets

    def __call__(self, f: np.ndarray) -> np.ndarray:
        return np.mean([m(f) for m in self.nets], axis=0)


def engine(spec: str) -> EngineNet | Ensemble | StudentNets:
    """The student of ``spec``: one net's path, several joined by "+" (an :class:`Ensemble`), or an .npz written by
    :func:`export` (one net or several; read by :func:`fipwc_cli.controllers.ce_student.load_nets`)."""
    if spec.endswith(".npz"):
        return load_nets(spec)  # the shipped controller's reader (float64, the same bits as the torch nets)
    nets = [EngineNet(torch.load(p, weights_only=False)) for p in spec.split("+")]
    return nets[0] if len(nets) == 1 else Ensemble(nets)


def export(spec: str, out: str) -> None:
    """The nets of ``spec`` (paths joined by "+") as one .npz of their float32 tensors (net i's ``i/name``), so the
    selected student is stored without torch's pickles (``controller=ce_student`` loads it)."""
    arrays = {}
    for i, p in enumerate(spec.split("+")):
        net = torch.load(p, weights_only=False)
        if getattr(net, "scale", None) is not None:
            raise ValueError(f"{p}: a net with compressed inputs; export stores plain nets only")
        arrays.update({f"{i}/{k}": v.numpy() for k, v in net.state_dict().items()})
    np.savez_compressed(out, **arrays)


def forward(net, f: np.ndarray) -> np.ndarray:
    """The normalised force (n,) of ``net`` (a :class:`Net`, an :class:`EngineNet` or an :class:`Ensemble`) at
    inputs ``f`` (n, d)."""
    if isinstance(net, (EngineNet, Ensemble, StudentNets)):
        return net(f)
    with torch.no_grad():
        return net(torch.from_numpy(f)).numpy().astype(float)


def forget_plan(planner: CEPlanner) -> None:
    """The Markov teacher's rule, before a re-plan: the previous plan ends now, so the re-plan cannot warm-start from
    it and starts from the law's run on the model (``fresh_iterations``)."""
    planner.end[:] = np.minimum(planner.end, planner.k)


def past(x: np.ndarray, rate: float, angle: float = np.inf) -> np.ndarray:
    """(n,) the runs at states ``x`` (n, 6) whose link rate exceeds ``rate`` [rad/s] or whose raw link angle leaves
    ±``angle`` [rad]; a non-finite state counts as past both: the guards' one rule (distil_guard.py)."""
    a = np.abs(np.nan_to_num(x, nan=np.inf))
    return np.any(a[:, [3, 5]] > rate, 1) | np.any(a[:, [2, 4]] > angle, 1)


class Distil(CEPlanner):
    """The planner's observers and guard; the teacher's plan labels every step; ``net`` (if any) drives a share
    1 − beta of the steps, drawn per run and step."""

    net: Net | None = None
    beta: float = 1.0
    plan: bool = True
    fresh_only: bool = False  # the Markov teacher: every re-plan from the law's run, none from the previous plan
    guard: float | None = None  # rad/s: a link rate above it hands the run to the drift law for good (distil_guard.py)
    rng = np.random.default_rng(0)

    def reset(self, n: int) -> None:
        super().reset(n)
        self.rows_f, self.rows_u, self.rows_alive = [], [], []

    def _replan(self, x: np.ndarray) -> None:
        if self.fresh_only:
            forget_plan(self)
        super()._replan(x)

    def features(self, x: np.ndarray, u_law: np.ndarray) -> np.ndarray:
        return inputs(x, self.obs.estimates(), self.model(), self.k / self.S, self.Fprev, u_law)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        u_law = self.observe(x)  # the planner's observers and its latched handover
        f = self.features(x, u_law)
        u_exp = None
        if self.plan:  # the teacher's label: the planner's own force here
            u_exp = self.plan_force(x, u_law)
            self.rows_f.append(f)
            self.rows_u.append(u_exp.astype(np.float32))
            self.rows_alive.append(~self.handed & np.all(np.isfinite(x), 1))
        u = u_exp
        if self.net is not None:
            u_net = self.Fmax * forward(self.net, f)
            if self.guard is not None:
                self.handed |= past(x, self.guard)
            u_net[self.handed] = u_law[self.handed]
            u = u_net if u_exp is None else np.where(self.rng.random(self.n) < self.beta, u_exp, u_net)
        self.applied(u)
        self.k += 1
        return u


def ctrl(seed: int, net=None, beta=1.0, plan=True, fresh: int | None = None, cls=None) -> tuple[Distil, object]:
    """The student on ``seed``'s scenario; ``fresh``: the Markov teacher, with that many iLQR iterations a re-plan;
    ``cls``: a subclass of :class:`Distil` to build instead. With ``net=None`` the teacher drives every step."""
    cfg, sc = scenario(seed)
    base = controller_from_cfg(cfg, sc)
    d = (cls or Distil).__new__(cls or Distil)
    d.__dict__.update(base.__dict__)
    d.net, d.beta, d.plan, d.rng = net, beta, plan, np.random.default_rng(seed)
    if fresh is not None:
        d.fresh_only, d.fresh_iterations = True, int(fresh)
    return d, sc


def runs_of(s: str) -> np.ndarray:
    """Run indices from "a:b" (a to b − 1) or a comma-separated list."""
    if ":" not in s:
        return np.array([int(v) for v in s.split(",")], dtype=np.int64)
    a, b = s.split(":")
    return np.arange(int(a), int(b))


def collect(seed: int, runs: np.ndarray, beta: float, out: str, net_path: str | None = None,
            fresh: int | None = None) -> None:
    net = torch.load(net_path, weights_only=False) if net_path else None
    d, sc = ctrl(seed, net, beta, fresh=fresh)
    t0 = time.process_time()
    r = rollout(d, sc, seed, runs)
    F, U, A = np.stack(d.rows_f, 1), np.stack(d.rows_u, 1), np.stack(d.rows_alive, 1)
    np.savez_compressed(out, f=F[A], u=U[A])
    teacher = "" if fresh is None else f" (Markov teacher, {fresh} iterations)"
    print(f"collect seed {seed} runs {runs[0]}-{runs[-1]} beta {beta}{teacher}: mean reward {r.reward.mean():.2f} "
          f"(median {np.median(r.reward):.2f}), {A.sum()} rows, {time.process_time() - t0:.0f} s CPU", flush=True)


def with_phase(F: np.ndarray) -> np.ndarray:
    """``F`` with 10 one-hot columns of the steps since the teacher's last re-plan, k mod 10 (k from column 17)."""
    k = np.rint(F[:, 17] * 1000).astype(np.int64)
    return np.column_stack([F, np.eye(10, dtype=np.float32)[k % 10]])


def load_rows(files: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The inputs (n, d) and the labels [N] (n,) of ``files``; "rows.npz*5" counts that file's rows five times."""
    parts = [(f.split("*")[0], int(f.split("*")[1]) if "*" in f else 1) for f in files]
    F = np.concatenate([np.load(f)["f"] for f, m in parts for _ in range(m)])
    U = np.concatenate([np.load(f)["u"] for f, m in parts for _ in range(m)])
    return F, U


def train(out: str, files: list[str], epochs: int = 40, phase: bool = False, seed: int = 0,
          scale: np.ndarray | None = None, note: str | None = None) -> None:
    """Fit a fresh net to the rows of ``files`` (5% held out); ``phase``: with :func:`with_phase`'s columns (a check,
    not scored); ``scale``: inputs compressed by :func:`squash` (distil_refit.py), standardised after it; ``note``:
    printed first, with the row count."""
    F, U = load_rows(files)
    if note is not None:
        print(f"train {out} ({note}) on {len(F)} rows", flush=True)
    F = with_phase(F) if phase else F
    s = None if scale is None else torch.from_numpy(scale)
    G = squash(torch.from_numpy(F), s).numpy()
    mu, sd = G.mean(0), G.std(0) + 1e-6
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(F))
    nval = len(F) // 20
    val, tr = idx[:nval], idx[nval:]
    Ft, Ut = torch.from_numpy(F), torch.from_numpy((U / 20.0).astype(np.float32))
    torch.manual_seed(seed)
    net = Net(F.shape[1], mu, sd)
    net.scale = s
    fit_rows(net, Ft, Ut, tr, val, rng, epochs)
    torch.save(net, out)


def report_rows(ep: int, epochs: int, v: torch.Tensor, labels: torch.Tensor, cpu: float) -> None:
    """:func:`fit_rows`'s default report: the held-out rows' RMS force error every 10 epochs and at the last."""
    if ep % 10 == 9 or ep == epochs - 1:
        print(f"epoch {ep + 1}: held-out rows' RMS force error {20 * v.pow(2).mean().sqrt():.3f} N "
              f"(labels' RMS {20 * labels.pow(2).mean().sqrt():.3f} N), {cpu:.0f} s CPU", flush=True)


def fit_rows(net: torch.nn.Module, Ft: torch.Tensor, Ut: torch.Tensor, tr: np.ndarray, val: np.ndarray,
             rng: np.random.Generator, epochs: int, lr: float = 1e-3, batch: int = 1024, report=report_rows) -> None:
    """Adam on the squared error of the normalised force over rows ``tr`` (a cosine schedule), then
    ``report(epoch, epochs, held-out errors, held-out labels, CPU s)`` after every epoch (``val``: held-out rows)."""
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    t0 = time.process_time()
    for ep in range(epochs):
        perm = torch.from_numpy(rng.permutation(tr))
        for j in range(0, len(perm), batch):
            b = perm[j:j + batch]
            loss = torch.nn.functional.mse_loss(net(Ft[b]), Ut[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
        with torch.no_grad():
            v = net(Ft[val]) - Ut[val]
        report(ep, epochs, v, Ut[val], time.process_time() - t0)


def score(seed: int, runs: np.ndarray, net_path: str, teacher: bool = False) -> None:
    net = torch.load(net_path, weights_only=False)
    d, sc = ctrl(seed, net, 0.0, plan=False)
    t0 = time.process_time()
    s = rollout(d, sc, seed, runs).reward
    cpu = time.process_time() - t0
    cfg, sc2 = scenario(seed, "drift_law")
    dl = rollout(controller_from_cfg(cfg, sc2), sc2, seed, runs).reward
    print(f"seed {seed} runs {runs[0]}-{runs[-1]}: student {s.mean():.2f} (median {np.median(s):.2f}, worst "
          f"{s.min():.1f}; {1000 * cpu / len(runs):.1f} ms CPU a run), drift law {dl.mean():.2f}; student − drift "
          f"law {np.mean(s - dl):+.2f} ± {1.96 * np.std(s - dl) / np.sqrt(len(runs)):.2f}, better on "
          f"{int((s > dl).sum())} of {len(runs)}; median of the paired difference {np.median(s - dl):+.2f}; runs below "
          f"−1,000 (spun links): student {int((s < -1000).sum())}, drift law {int((dl < -1000).sum())}", flush=True)
    if teacher:
        d, sc = ctrl(seed)
        p = rollout(d, sc, seed, runs).reward
        print(f"  planner {p.mean():.2f} (median {np.median(p):.2f}); student − planner {np.mean(s - p):+.2f} ± "
              f"{1.96 * np.std(s - p) / np.sqrt(len(runs)):.2f}; student / planner {s.mean() / p.mean():.3f}",
              flush=True)


def fit(net_path: str, rows: str) -> None:
    """How well the net matches the teacher's labels on a file of rows, by time in the episode (column 17 = k/steps)."""
    net = torch.load(net_path, weights_only=False)
    d = np.load(rows)
    f, u = d["f"], d["u"]
    with torch.no_grad():
        x = with_phase(f) if net.mu.shape[0] > f.shape[1] else f
        e = 20.0 * net(torch.from_numpy(x)).numpy() - u
    t = f[:, 17]
    print(f"{net_path} on {rows}: RMS error {np.sqrt((e ** 2).mean()):.2f} N, labels' RMS "
          f"{np.sqrt((u ** 2).mean()):.2f} N")
    for a, b in ((0.0, 0.1), (0.1, 0.3), (0.3, 0.6), (0.6, 1.01)):
        m = (t >= a) & (t < b)
        print(f"  t in [{10 * a:.0f}, {min(10 * b, 10):.0f}) s: error {np.sqrt((e[m] ** 2).mean()):.2f} N, labels "
              f"{np.sqrt((u[m] ** 2).mean()):.2f} N, rows with |φ| > π/2 {np.mean(np.abs(f[m, 2]) > np.pi / 2):.2f}")


if __name__ == "__main__":
    cmd, *a = sys.argv[1:]
    fresh_it = None
    if a and a[-1].startswith("fresh="):  # collect ... fresh=N: the Markov teacher
        fresh_it = int(a.pop()[len("fresh="):])
    if cmd == "collect":
        collect(int(a[0]), runs_of(a[1]), float(a[2]), a[3], a[4] if len(a) > 4 else None, fresh_it)
    elif cmd == "train":
        train(a[0], a[1:])
    elif cmd == "train-phase":
        train(a[0], a[1:], phase=True)
    elif cmd == "fit":
        fit(a[0], a[1])
    elif cmd == "export":
        export(a[0], a[1])
    else:
        score(int(a[0]), runs_of(a[1]), a[2], teacher=len(a) > 3)
