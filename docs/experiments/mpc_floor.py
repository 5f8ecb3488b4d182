"""What the d_ż floor is made of, and the MPC rows (controller=mpc, mpc_oracle, mpc_hybrid) against the
nonlinear law, paired on the same runs of seed 0 (evaluation) and tuned on seed 1000 only.

Parts (each variant's per-run results are cached under outputs/mpc_floor/, so parts can be run one at a time):

* ``floor``: the critical drift of each link of every run and the share of each run spent past it. With the ż
  sample y added to ż after every step, a bounded cart speed needs a mean cart acceleration of −y/dt, so in the
  cart's frame the links feel a steady sideways pseudo-gravity y/dt. At rest (φ̇ = θ̇ = 0, q̈ = [a, 0, 0]) the φ and
  θ rows of ``M(q) q̈ = Q`` decouple, and each link rests where ``M_{αz}(α) a = Q_α(α)``. Evaluated with the
  project's own ``mass_matrix`` and ``generalized_forces`` (fipwc_cli/model/dynamics.py) on a fine angle grid, the
  largest |a| with a rest state on the branch through upright (the fold) gives the critical drift
  y_c = dt·max|a|. A link whose spring does not beat gravity (k L < m g) has no stable rest at any drift: y_c = 0.
* ``eval``: each controller on --runs runs of seed 0 in both scenarios: mean, median, 5th percentile, max |F|,
  solver failures, time per step; the cost split by term (Σ dt wᵢ xᵢ², Σ dt 0.1 F²) and, with d_ż, by phase
  (A: |y| below both links' y_c; B: past one; C: past both).
* ``sweep``: the horizon sweep of controller=mpc (and the hybrid) on --sweep-runs runs of seed 1000 with d_ż.
* ``report`` (also run after each part): prints the tables from the cache and draws mpc_floor.png.

    python docs/experiments/mpc_floor.py --part floor|eval|sweep|report [--runs 200] [--only mpc,mpc_hybrid]
    (log: docs/experiments/mpc_floor.log; notes: docs/experiments/mpc_floor.md)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.model.dynamics import generalized_forces, mass_matrix
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose

CACHE = Path("outputs/mpc_floor")
HERE = Path(__file__).resolve().parent
TERMS = ("z", "zdot", "phi", "phidot", "theta", "thetadot", "force")
# evaluated rows: (key, controller preset, extra overrides)
ROWS = {
    "nonlinear": ("nonlinear", []),
    "mpc": ("mpc", []),
    "mpc_adaptive": ("mpc", ["controller.plant=adaptive", "controller.label='mpc (adaptive plant)'"]),
    "mpc_oracle": ("mpc_oracle", []),
    "mpc_hybrid": ("mpc_hybrid", []),
    "mpc_no_handover": ("mpc", ["controller.drift_handover=null", "controller.label='mpc (no drift handover)'"]),
}


def critical_drift(p, dt: float) -> np.ndarray:
    """(N, 2) critical ż drifts [m/s] of (beam φ, tip θ) for the plants of p (module docstring)."""
    n = p.batch_size or 1
    grid = np.linspace(1e-4, 0.5 * np.pi - 1e-3, 4000)
    out = np.zeros((n, 2))
    for i in range(n):
        pi = p.run(i) if p.batch_size else p
        for col, idx in ((0, 2), (1, 4)):
            x = np.zeros((grid.size, 6))
            x[:, idx] = grid
            Q = generalized_forces(x, 0.0, pi)[:, idx // 2]
            M = mass_matrix(x, pi)[:, idx // 2, 0]
            a = -Q / M  # the deceleration that holds the link at rest at this angle (leaning towards +)
            if a[0] <= 0:  # the spring does not beat gravity: no stable rest near upright at any drift
                continue
            first_drop = np.flatnonzero(np.diff(a) < 0)
            k = first_drop[0] if first_drop.size else a.size - 1
            out[i, col] = dt * a[k]
    return out


class _Timed:
    def __init__(self, ctrl):
        self.ctrl, self.name, self.t, self.n = ctrl, ctrl.name, 0.0, 0

    def reset(self, n):
        self.ctrl.reset(n) if hasattr(self.ctrl, "reset") else None

    def __call__(self, x):
        t = time.perf_counter()
        u = self.ctrl(x)
        self.t += time.perf_counter() - t
        self.n += x.shape[0]
        return u


def _compose(overrides: list[str]):
    """compose, retried for a while: a config being edited in the working tree can fail to compose for a moment."""
    from hydra.errors import ConfigCompositionException

    for attempt in range(60):
        try:
            return compose(overrides)
        except ConfigCompositionException:
            if attempt == 59:
                raise
            time.sleep(10)
    return None


def evaluate(key: str, scen: str, seed: int, runs: np.ndarray, chunk: int, extra: list[str] | None = None) -> dict:
    preset, over = ROWS[key] if key in ROWS else (key, [])
    cfg = _compose([f"controller={preset}", *over, *(extra or [])])
    sc = variant(scenario_from_cfg(cfg), scen)
    ctrl = controller_from_cfg(cfg, sc)
    w = np.asarray(sc.reward.weights)
    dt = sc.sim.dt
    res = {k: [] for k in ("reward", "max_abs_force", "solver_failures", "drift_handover", "terms", "phase", "yz")}
    timed = _Timed(ctrl)
    for c in range(0, len(runs), chunk):
        r_ = runs[c:c + chunk]
        if getattr(ctrl, "plant", None) == "true":
            pxi, _ = draw_runs(seed, r_, 1)
            ctrl.bind_plant(sc.uncertainty.apply(sc.plant, pxi))
        r = rollout(timed, sc, seed, r_, record=True)
        tr = r.trajectory
        alive = tr["alive"]
        x1 = tr["x"][:, 1:]
        terms = np.concatenate([dt * w * x1 ** 2, dt * sc.reward.force_weight * tr["force"][..., None] ** 2], -1)
        terms = np.where(alive[..., None], terms, 0.0)
        res["reward"].append(r.reward)
        res["max_abs_force"].append(r.max_abs_force)
        st = ctrl.run_stats() if hasattr(ctrl, "run_stats") else {}
        res["solver_failures"].append(st.get("solver_failures", np.zeros(len(r_), dtype=int)))
        res["drift_handover"].append(st.get("drift_handover", np.zeros(len(r_), dtype=bool)))
        res["terms"].append(terms.sum(1))
        res["yz"].append(tr["disturbance"][:, :, 0])
        res["phase"].append(terms)  # summed into phases in report (needs the critical drifts)
        print(f"  {key} {scen} runs {r_[0]}..{r_[-1]} done ({timed.t:.0f} s in the controller)", flush=True)
    out = {k: np.concatenate(v) for k, v in res.items()}
    out["step_time"] = np.array(timed.t / max(timed.n, 1))
    # phases need the per-run critical drifts of this scenario's plants
    pxi, _ = draw_runs(seed, runs, 1)
    yc = critical_drift(sc.uncertainty.apply(sc.plant, pxi), dt)
    past = (np.abs(out["yz"])[..., None] > yc[:, None, :]).sum(-1)  # 0, 1 or 2 links past their drift
    ph = out.pop("phase")
    out["phase"] = np.stack([np.where((past == j)[..., None], ph, 0.0).sum(1) for j in range(3)], 1)  # (N, 3, 7)
    out["phase_steps"] = np.stack([(past == j).sum(1) for j in range(3)], 1)
    out.pop("yz")
    return out


def cache_path(key: str, scen: str, seed: int, n: int) -> Path:
    return CACHE / f"{key}-{scen}-seed{seed}-{n}.npz"


def stats_row(label: str, d: dict, base: dict | None) -> str:
    w = d["reward"]
    better = "" if base is None else f"{(w > base['reward']).sum()}/{w.size}"
    rel = "" if base is None else f"{100 * (w.mean() / base['reward'].mean() - 1):+.1f}%"
    return (f"| {label} | {w.mean():.2f} | {np.median(w):.2f} | {np.percentile(w, 5):.2f} | "
            f"{d['max_abs_force'].max():.1f} | {int(d['solver_failures'].sum())} "
            f"({int((d['solver_failures'] > 0).sum())} runs) | {int(d['drift_handover'].sum())} | "
            f"{1e3 * float(d['step_time']):.2f} | {rel} | {better} |")


def report(runs: int, seed: int = 0) -> None:
    print(f"\n## Rows: {runs} runs of seed {seed}, paired (same plants and gusts); F_max = 20 N")
    labels = {"nonlinear": "nonlinear law", "mpc": "mpc (nominal plant)", "mpc_adaptive": "mpc (adaptive plant)",
              "mpc_oracle": "MPC (true plant, oracle)", "mpc_hybrid": "mpc_hybrid (nominal plant)",
              "mpc_no_handover": "mpc (nominal, no drift handover)"}
    for scen in ("no_zdot", "paper"):
        bp = cache_path("nonlinear", scen, seed, runs)
        if not bp.exists():
            continue
        base = dict(np.load(bp))
        print(f"\n### {scen}\n")
        print("| controller | mean | median | p5 | max abs F | solver failures | drift handovers | ms/run-step "
              "| vs law (mean) | better on |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        rows = {}
        for key, lab in labels.items():
            p = cache_path(key, scen, seed, runs)
            if p.exists():
                rows[key] = dict(np.load(p))
                print(stats_row(lab, rows[key], None if key == "nonlinear" else base))
        print(f"\nCost by term (mean per run; {', '.join(TERMS)})\n")
        print("| controller | " + " | ".join(TERMS) + " |")
        print("|---|" + "---:|" * len(TERMS))
        for key, d in rows.items():
            print(f"| {labels[key]} | " + " | ".join(f"{v:.2f}" for v in d["terms"].mean(0)) + " |")
        if scen == "paper":
            print("\nCost by phase (mean per run; A: |y_ż| below both links' critical drift, B: past one, C: past "
                  "both; the share of steps in each phase is the same for every row)\n")
            d0 = rows["nonlinear"]
            share = d0["phase_steps"].sum(0) / d0["phase_steps"].sum()
            print(f"share of steps: A {share[0]:.1%}, B {share[1]:.1%}, C {share[2]:.1%}\n")
            print("| controller | A | B | C | C: angles (φ, θ) | C: rates (φ̇, θ̇) | C: cart (z, ż) | C: force |")
            print("|---|---:|---:|---:|---:|---:|---:|---:|")
            for key, d in rows.items():
                ph = d["phase"].mean(0)  # (3, 7)
                c = ph[2]
                print(f"| {labels[key]} | {ph[0].sum():.2f} | {ph[1].sum():.2f} | {ph[2].sum():.2f} | "
                      f"{c[2] + c[4]:.2f} | {c[3] + c[5]:.2f} | {c[0] + c[1]:.2f} | {c[6]:.2f} |")


def part_floor(runs: int) -> None:
    register_configs()
    sc = scenario_from_cfg(compose(["controller=nonlinear"]))
    dt, steps = sc.sim.dt, sc.sim.steps
    r = np.arange(runs)
    pxi, oxi = draw_runs(0, r, steps)
    p = sc.uncertainty.apply(sc.plant, pxi)
    yc = critical_drift(p, dt)
    ycn = critical_drift(sc.plant, dt)[0]
    # closed form of the fold for a check: cos³α* = m g / (k r'), y_c = dt (k r' sin α* − m g tan α*)/m_link
    pl = sc.plant
    cth = (pl.m_t * pl.g / (pl.k1 * pl.L)) ** (1 / 3)
    th = np.arccos(cth)
    yth = dt * (pl.k1 * pl.L * np.sin(th) - pl.m_t * pl.g * np.tan(th)) / pl.m_t
    y = sc.disturbance.paths(oxi, dt)[:, :, 0]
    past = np.abs(y)[..., None] > yc[:, None, :]
    share = past.mean(1)
    np.savez(CACHE / "floor-seed0.npz", yc=yc, share=share, absy=np.abs(y), k=np.stack(
        [np.asarray(getattr(p, n)) for n in UNCERTAIN], -1))
    print(f"## The floor: critical drifts, {runs} runs of seed 0 (d_ż on)\n")
    print(f"nominal plant: beam y_c = {ycn[0]:.4f} m/s, tip y_c = {ycn[1]:.4f} m/s (closed form of the tip's fold: "
          f"{yth:.4f} m/s)")
    for j, nm in enumerate(("beam (φ, k2)", "tip (θ, k1)")):
        q = np.percentile(yc[:, j], [5, 25, 50, 75, 95])
        print(f"{nm}: y_c percentiles 5/25/50/75/95 = {', '.join(f'{v:.4f}' for v in q)} m/s; no stable rest at any "
              f"drift (spring weaker than gravity): {(yc[:, j] == 0).sum()} runs; min of the rest "
              f"{yc[yc[:, j] > 0, j].min():.4f} m/s")
        print(f"  share of the episode past it: median {np.median(share[:, j]):.1%}; runs past it for ≥ 20% of the "
              f"episode: {(share[:, j] >= 0.2).sum()}/{runs}; never past it: {(share[:, j] == 0).sum()}/{runs}")
    both = past.all(-1).mean(1)
    anyp = past.any(-1).mean(1)
    print(f"either link past its drift: median share {np.median(anyp):.1%}, ≥ 20% of the episode in "
          f"{(anyp >= 0.2).sum()}/{runs} runs; both past: median share {np.median(both):.1%}")
    print(f"|y_ż| at the end of the episode: median {np.median(np.abs(y[:, -1])):.3f} m/s, 90th percentile "
          f"{np.percentile(np.abs(y[:, -1]), 90):.3f} m/s")


def part_eval(runs: int, only: list[str], chunk: int) -> None:
    register_configs()
    for scen in ("no_zdot", "paper"):
        for key in only:
            p = cache_path(key, scen, 0, runs)
            if p.exists():
                continue
            t = time.time()
            d = evaluate(key, scen, 0, np.arange(runs), chunk)
            np.savez(p, **d)
            print(f"{key} {scen}: mean {d['reward'].mean():.2f} in {time.time() - t:.0f} s", flush=True)


def part_sweep(runs: int, horizons: list[int]) -> None:
    register_configs()
    r = np.arange(runs)
    print(f"\n## Horizon sweep: {runs} runs of seed 1000 (tuning seed), d_ż on, F_max = 20 N, hold = replan = 5")
    print("| controller | horizon | mean | median | better than the law on | solver failures | ms/run-step |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    base = evaluate("nonlinear", "paper", 1000, r, runs)
    print(f"| nonlinear law | | {base['reward'].mean():.2f} | {np.median(base['reward']):.2f} | | | |", flush=True)
    for key, extra in (("mpc", ["controller.drift_handover=null"]), ("mpc_hybrid", [])):
        for h in horizons:
            d = evaluate(key, "paper", 1000, r, runs, extra=[*extra, f"controller.horizon={h}"])
            w = d["reward"]
            print(f"| {key}{' (no drift handover)' if key == 'mpc' else ''} | {h} | {w.mean():.2f} | "
                  f"{np.median(w):.2f} | {(w > base['reward']).sum()}/{runs} | {int(d['solver_failures'].sum())} | "
                  f"{1e3 * float(d['step_time']):.2f} |", flush=True)


def figure(runs: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fl = np.load(CACHE / "floor-seed0.npz")
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for j, nm in enumerate(("beam φ", "tip θ")):
        ax[0].hist(fl["share"][:, j] * 100, bins=20, range=(0, 100), alpha=0.6, label=nm)
    ax[0].set_xlabel("share of the episode with |y_ż| past the link's critical drift [%]")
    ax[0].set_ylabel("runs")
    ax[0].set_title(f"seed 0, {fl['share'].shape[0]} runs, d_ż on")
    ax[0].legend()
    keys = [k for k in ("nonlinear", "mpc_no_handover", "mpc", "mpc_hybrid")
            if cache_path(k, "paper", 0, runs).exists()]
    if keys:
        width = 0.8 / len(keys)
        for i, k in enumerate(keys):
            t = np.load(cache_path(k, "paper", 0, runs))["terms"].mean(0)
            ax[1].bar(np.arange(len(TERMS)) + i * width, t, width, label=k)
        ax[1].set_xticks(np.arange(len(TERMS)) + 0.4 - width / 2, TERMS)
        ax[1].set_ylabel("mean cost per run")
        ax[1].set_title("cost by term with d_ż (seed 0)")
        ax[1].legend()
    fig.tight_layout()
    fig.savefig(HERE / "mpc_floor.png", dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=["floor", "eval", "sweep", "report"], required=True)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--only", default="nonlinear,mpc,mpc_hybrid,mpc_adaptive,mpc_oracle")
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--sweep-runs", type=int, default=8)
    ap.add_argument("--horizons", default="10,30,60")
    a = ap.parse_args()
    CACHE.mkdir(parents=True, exist_ok=True)
    if a.part == "floor":
        part_floor(a.runs)
    elif a.part == "eval":
        part_eval(a.runs, a.only.split(","), a.chunk)
    elif a.part == "sweep":
        part_sweep(a.sweep_runs, [int(h) for h in a.horizons.split(",")])
    register_configs()
    if a.part in ("eval", "report"):
        report(a.runs)
        if (CACHE / "floor-seed0.npz").exists():
            figure(a.runs)


if __name__ == "__main__":
    main()
