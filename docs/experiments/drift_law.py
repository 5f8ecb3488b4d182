"""The drift law (``controller=drift_law``): diagnosis of the nonlinear law with d_ż, tuning, and its rows.

Parts (each prints what its log records; none of them touches seed 0):

* ``diagnose``: the nonlinear law and the clairvoyant bound on runs 0-29 of tuning seed 1000 with d_ż, cost by term
  (the split of ``clairvoyant_terms.py``) per second and per half second of the first 3 s, when the links fall, and
  the late-phase force balance (F and ż regressed on the drift y).
* ``tune``: CMA-ES (the ``cma`` package, as ``fipwc_cli.tune.nonlinear_cma``) over the 26 tuned coefficients of
  ``fipwc_cli/controllers/drift_law.py`` from zero (the nonlinear law) or from the preset, each generation's
  candidates as one batch on the same runs (common random numbers): objective the mean reward over the scenarios
  (``--scenarios``), runs 0..R-1 of seed 1001.
* ``observer``: the drift observer's errors (runs 0-299 of seed 1004, drift mode off), with and without d_ż.
* ``linear``: closed-loop link modes at the drift-tilted hanging rest, the nonlinear law's and a discrete LQR's.
* ``scan``: the rest filter and the friction compensation on a grid around the preset (runs 0-149 of seed 1005),
  and "force damping" c · φ̇ cos φ on a fallen link added to the nonlinear law (runs 0-199 of seed 1001).
* ``verify``: the preset against the nonlinear law on fresh tuning seeds 1002 and 1003 (1,000 runs each), paired.

The rows on seed 0 (evaluation only) are ``docs/experiments/drift_law_eval.py``'s, from ``fipwc mc`` studies.

    python docs/experiments/drift_law.py diagnose > docs/experiments/drift_law_diagnose.log
    python docs/experiments/drift_law.py observer > docs/experiments/drift_law_observer.log
    python docs/experiments/drift_law.py linear > docs/experiments/drift_law_linear.log
    python docs/experiments/drift_law.py tune --runs 250 --generations 60 --scenarios paper,no_zdot \
        > docs/experiments/drift_law_tune1.log   (13 coefficients: the code then had no drift_corrections)
    python docs/experiments/drift_law.py tune --runs 300 --generations 120 --start preset --sigma0 0.3 \
        --cma-seed 2 > docs/experiments/drift_law_tune2.log
    python docs/experiments/drift_law.py scan > docs/experiments/drift_law_scan.log
    python docs/experiments/drift_law.py verify > docs/experiments/drift_law_verify.log
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.controllers import drift_law
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.sim.batch import rollout
from fipwc_cli.validate import compose

TERMS = ("z", "ż", "φ", "φ̇", "θ", "θ̇")
# Coordinate scales of the search (CMA-ES works on x / scale): a fifth of the law's coefficient, then c_v, c_z, a.
LAW = drift_law.handover_law(None).params


def scales() -> np.ndarray:
    return np.concatenate([0.2 * np.abs(LAW), 0.2 * np.abs(LAW), [0.5, 1.0, 10.0, 30.0, 10.0, 0.2]])


def preset_row() -> np.ndarray:
    """The tuned coefficients of ``conf/controller/drift_law.yaml`` (a search's start)."""
    from omegaconf import OmegaConf

    node = OmegaConf.to_container(compose(["controller=drift_law"]).controller, resolve=True)
    return drift_law.tuned_row(drift_law.checked(node))


def split(sc, x: np.ndarray, F: np.ndarray, alive: np.ndarray) -> dict[str, np.ndarray]:
    """Per-run, per-step cost by term (N, steps): ``dt·wᵢ·x_{k+1,i}²`` and ``dt·0.1·F_k²`` while alive."""
    w, dt = np.asarray(sc.reward.weights), sc.sim.dt
    out = {t: dt * w[i] * x[:, 1:, i] ** 2 * alive for i, t in enumerate(TERMS)}
    out["F"] = dt * sc.reward.force_weight * F ** 2 * alive
    return out


def recorded(controller: str, scenario: str, seed: int, runs: np.ndarray, extra=()):
    cfg = compose([f"controller={controller}", f"disturbance={scenario}", f"seed={seed}", *extra])
    sc = scenario_from_cfg(cfg)
    return sc, rollout(controller_from_cfg(cfg, sc), sc, seed, runs, record=True)


def diagnose(n: int = 30, seed: int = 1000) -> None:
    runs = np.arange(n)
    rows = {}
    for c in ("nonlinear", "clairvoyant", "drift_law"):
        t0 = time.perf_counter()
        sc, res = recorded(c, "paper", seed, runs)
        tr = res.trajectory
        rows[c] = (split(sc, tr["x"], tr["force"], tr["alive"]), tr, res)
        print(f"{c}: {n} runs of seed {seed}, mean reward {res.reward.mean():.2f} ({time.perf_counter() - t0:.0f} s)")
    print(f"\n### cost per run by term, runs 0-{n - 1} of seed {seed}, d_ż\n")
    print("| controller | " + " | ".join((*TERMS, "F", "total")) + " |\n|---|" + "---:|" * 8)
    for c, (cs, _, res) in rows.items():
        print(f"| {c} | " + " | ".join(f"{cs[k].sum(1).mean():.2f}" for k in (*TERMS, "F"))
              + f" | {-res.reward.mean():.2f} |")
    profile({c: rows[c] for c in ("nonlinear", "clairvoyant")})
    phases(rows)
    late_phase(rows)


def profile(rows) -> None:
    """The law's and the bound's cost per run by term, per second and per half second of the first 3 s."""
    cols = ("φ̇", "θ̇", "F", "φ", "θ")
    for width, upto, label in ((100, 1000, "per second"), (50, 300, "per half second, first 3 s")):
        print(f"\n### {label}: cost per run, law | bound\n")
        print("| t [s] | " + " | ".join(f"{k} law | {k} bound" for k in cols) + " |\n|---|" + "---:|" * 10)
        for s0 in range(0, upto, width):
            sl = slice(s0, s0 + width)
            cells = [f"{rows[c][0][k][:, sl].sum(1).mean():.2f}" for k in cols for c in rows]
            print(f"| {s0 / 100:.1f}-{(s0 + width) / 100:.1f} | " + " | ".join(cells) + " |")


def late_phase(rows) -> None:
    """Fall times; the late phase's force balance (F and ż regressed on y) and the spectra of φ̇, θ̇ and F."""
    print("\n### when the links fall (first step with |angle| > 0.5 rad), and the late phase (t ≥ 5 s)\n")
    late, bands = slice(500, 1000), ((0, 1), (1, 2), (2, 4), (4, 8), (8, 51))
    f = np.fft.rfftfreq(500, 0.01)
    for c, (_, tr, _) in rows.items():
        x, F, y = tr["x"], tr["force"], tr["disturbance"][..., 0]
        for nm, i in (("φ", 2), ("θ", 4)):
            hit = np.abs(x[:, :, i]) > 0.5
            fall = np.where(hit.any(1), hit.argmax(1), -1)
            print(f"{c} {nm}: median fall at step {int(np.median(fall[fall >= 0]))}, never in {(fall < 0).sum()}")
        A = np.stack([y[:, late].ravel(), np.ones(y[:, late].size)], 1)
        kf = np.linalg.lstsq(A, F[:, late].ravel(), rcond=None)[0]
        kv = np.linalg.lstsq(A, x[:, :-1][:, late, 1].ravel(), rcond=None)[0]
        print(f"{c} late: rms F {np.sqrt((F[:, late] ** 2).mean()):.2f} N, F ≈ {kf[0]:.1f}·y, ż ≈ {kv[0]:.2f}·y, "
              f"rms φ̇ {np.sqrt((x[:, late, 3] ** 2).mean()):.2f}, rms θ̇ {np.sqrt((x[:, late, 5] ** 2).mean()):.2f}, "
              f"mean |z| {np.abs(x[:, late, 0]).mean():.2f} m")
        for nm, sig in (("φ̇", x[:, late, 3]), ("θ̇", x[:, late, 5]), ("F", F[:, late])):
            pw = (np.abs(np.fft.rfft(sig - sig.mean(1, keepdims=True), axis=1)) ** 2).mean(0)
            print(f"    {nm} power by band: " + ", ".join(
                f"{a}-{min(b, 50)} Hz {pw[(f >= a) & (f < b)].sum() / pw.sum():.0%}" for a, b in bands))


def observer(seed: int = 1004, n: int = 300) -> None:
    """The drift observer's errors against the true ż samples and b₁+b₂+b₃, and the drift evidence without d_ż."""
    from omegaconf import OmegaConf

    class Recorded(drift_law.DriftLaw):
        def reset(self, m):
            super().reset(m)
            self.h = []

        def __call__(self, x):
            u = super().__call__(x)
            self.h.append((self.y.copy(), np.sqrt(np.maximum(self.P[:, 2], 0.0)), self.beta.copy()))
            return u

    print(f"| scenario ({n} runs of seed {seed}) | ŷ RMS error [m/s] | after 1 s | normalised RMS | "
          "median |β̂ − β|/β at 10 s | runs whose evidence passes drift_dead |\n|---|---:|---:|---:|---:|---:|")
    for scen in ("paper", "no_zdot"):
        cfg = compose(["controller=drift_law", f"disturbance={scen}", f"seed={seed}", "controller.drift_dead=100.0",
                       "controller.drift_full=200.0"])  # drift mode off: the nonlinear law's trajectories
        sc = scenario_from_cfg(cfg)
        c = drift_law.checked(OmegaConf.to_container(cfg.controller, resolve=True))
        law = Recorded(drift_law.handover_law(None), drift_law.tuned_row(c), drift_law.observer_for(sc, c["meas_std"]),
                       sc.sim.F_max, c["drift_dead"], c["drift_full"], c["drift_sigmas"])
        res = rollout(law, sc, seed, np.arange(n), record=True)
        yh, sd, bh = (np.array([h[i] for h in law.h]).T for i in range(3))
        y = res.trajectory["disturbance"][..., 0]
        err = yh[:, 1:] - y[:, :-1]  # the estimate after call k is of the sample added after step k-1
        beta = res.params["b1"] + res.params["b2"] + res.params["b3"]
        ev = np.abs(yh) - 3.0 * sd
        print(f"| {scen} | {np.sqrt((err ** 2).mean()):.4f} | {np.sqrt((err[:, 100:] ** 2).mean()):.4f} | "
              f"{np.sqrt(((err / sd[:, 1:]) ** 2).mean()):.2f} | {np.median(np.abs(bh[:, -1] - beta) / beta):.3f} | "
              f"{int((ev.max(1) > 0.002).sum())} |")


def linear() -> None:
    """Closed-loop link modes at the drift-tilted hanging rest (nominal plant, drift y held): the nonlinear law's,
    and a discrete LQR's on the reward's weights, from finite-difference Jacobians of the engine's step."""
    import scipy.linalg as sl

    from fipwc_cli.model.integrators import rk4_step

    sc = scenario_from_cfg(compose(["disturbance=none"]))
    p, law = sc.plant, drift_law.handover_law(None)

    def step(x, y, F=None):
        u = np.clip(law(x[None]), -20, 20) if F is None else np.array([F])
        xn = rk4_step(x[None], u, p, 0.01)[0]
        xn[1] += y
        return xn

    def jac(f, x, h=1e-6):
        return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))]).T

    def modes(J):
        lam = np.log(np.linalg.eigvals(J).astype(complex)) / 0.01
        lam = lam[(lam.imag > 0) & (lam.imag < 200)]
        return ", ".join(f"{v.real:.1f} ± {v.imag:.1f}j (ζ {-v.real / abs(v):.2f})" for v in lam)

    print("| drift y [m/s] | rest φ, θ [rad] | nonlinear law | LQR, R = 0.1 | LQR, R = 0.02 |\n|---:|---|---|---|---|")
    for y in (0.0, 0.1, 0.2):
        x = np.array([0, 0, np.pi - 0.1, 0, np.pi - 0.1, 0.0])
        for _ in range(3000):
            x = step(x, y)
        for _ in range(20):
            x = x - np.linalg.solve(jac(lambda v, y=y: step(v, y), x) - np.eye(6), step(x, y) - x)
        F0 = float(np.clip(law(x[None]), -20, 20)[0])
        A = jac(lambda v, y=y, F0=F0: step(v, y, F0), x)
        B = ((step(x, y, F0 + 1e-6) - step(x, y, F0 - 1e-6)) / 2e-6)[:, None]
        cells = []
        for R in (0.1, 0.02):
            Pm = sl.solve_discrete_are(A, B, np.diag(sc.reward.weights), np.array([[R]]))
            K = np.linalg.solve(R + B.T @ Pm @ B, B.T @ Pm @ A)
            cells.append(modes(A - B @ K))
        own = modes(jac(lambda v, y=y: step(v, y), x))
        print(f"| {y} | {x[2]:.2f}, {x[4]:.2f} | {own} | " + " | ".join(cells) + " |")


def phases(rows) -> None:
    """Cost per run by phase: upright (both |angles| ≤ 0.5 rad so far), falling (the first second after either link
    first passes 0.5 rad), fallen (after that); and by the drift's size, |y_ż| below or above 0.1 m/s."""
    print("\n### by phase (each run's own fall time, the law's and the bound's) and by drift size\n")
    print("| controller | phase | share of steps | φ̇ | θ̇ | F | φ + θ | total |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for c, (cs, tr, _) in rows.items():
        x, y = tr["x"][:, 1:], np.abs(tr["disturbance"][..., 0])
        k = np.arange(x.shape[1])[None]
        out = (np.abs(x[..., 2]) > 0.5) | (np.abs(x[..., 4]) > 0.5)
        first = np.where(out.any(1), out.argmax(1), x.shape[1])[:, None]
        masks = {"upright": k < first, "falling (1 s)": (k >= first) & (k < first + 100), "fallen": k >= first + 100,
                 "|y| < 0.1 m/s": y < 0.1, "|y| ≥ 0.1 m/s": y >= 0.1}
        total = sum(cs.values())
        for nm, m in masks.items():
            cell = [f"{(cs[t] * m).sum(1).mean():.2f}" for t in ("φ̇", "θ̇", "F")]
            print(f"| {c} | {nm} | {m.mean():.0%} | " + " | ".join(cell)
                  + f" | {((cs['φ'] + cs['θ']) * m).sum(1).mean():.2f} | {(total * m).sum(1).mean():.2f} |")


def objective(thetas: np.ndarray, scs, seed: int, runs: np.ndarray, conf: dict) -> np.ndarray:
    """Mean reward over the scenarios for each candidate (P,), every candidate on the same runs."""
    P, R = len(thetas), len(runs)
    pxi, oxi = draw_runs(seed, runs, scs[0].sim.steps)
    draws = (np.tile(pxi, (P, 1)), np.tile(oxi, (P, 1, 1)))
    out = np.zeros(P)
    for sc in scs:
        ctrl = drift_law.build(conf, sc, tuned=np.repeat(thetas, R, axis=0))
        out += rollout(ctrl, sc, seed, np.tile(runs, P), draws=draws).reward.reshape(P, R).mean(1) / len(scs)
    return out


def tune(seed: int, runs: int, generations: int, popsize: int, sigma0: float, cma_seed: int, start: str,
         scenarios: str) -> None:
    import cma

    conf = {"name": "drift_law"}
    scs = [scenario_from_cfg(compose(["controller=drift_law", f"disturbance={s}"])) for s in scenarios.split(",")]
    S, rr = scales(), np.arange(runs)
    x0 = np.zeros(len(S)) if start == "law" else preset_row() / S
    best_x, best_v = x0 * S, float(objective(x0[None] * S, scs, seed, rr, conf)[0])
    print(f"tuning seed {seed}, runs 0-{runs - 1}, scenarios {scenarios}; popsize {popsize}, sigma0 {sigma0}, "
          f"cma seed {cma_seed}\nstart ({'the nonlinear law' if start == 'law' else 'the preset'}): {best_v:.3f}",
          flush=True)
    es = cma.CMAEvolutionStrategy(list(x0), sigma0, {"popsize": popsize, "seed": cma_seed, "verbose": -9})
    t0 = time.perf_counter()
    for g in range(generations):
        xs = np.asarray(es.ask())
        v = objective(xs * S, scs, seed, rr, conf)
        es.tell(list(xs), list(-v))
        j = int(np.argmax(v))
        if v[j] > best_v:
            best_x, best_v = xs[j] * S, float(v[j])
        print(f"gen {g + 1:3d}  best {v[j]:9.3f}  median {np.median(v):9.3f}  overall {best_v:9.3f}  "
              f"sigma {es.sigma:.3f}  {time.perf_counter() - t0:6.0f} s", flush=True)
    print(f"\nbest objective {best_v:.3f}; conf/controller/drift_law.yaml:")
    for k, v in zip(drift_law.TUNED, best_x, strict=True):
        print(f"  {k}: {v:.5g}")
    print(f"row: {best_x.tolist()}")


def scan(seed: int = 1005, n: int = 150) -> None:
    """The rest filter (h_φ, h_θ) and the friction compensation c_β added to the preset, on a grid (they did not
    help, so the preset keeps them at 0)."""
    import itertools

    sc = scenario_from_cfg(compose(["controller=drift_law", "disturbance=paper"]))
    base, names = preset_row(), list(drift_law.TUNED)
    idx = [names.index(k) for k in ("rest_phi", "rest_theta", "friction_comp")]
    print(f"| rest_rate [1/s] | rest_phi [N] | rest_theta [N] | friction_comp | mean, runs 0-{n - 1} of seed {seed} |")
    print("|---:|---:|---:|---:|---:|")
    for lam in (1.0, 4.0):
        grid = list(itertools.product((-138.0, -70.0, 0.0), (-50.0, 0.0), (-0.3, 0.0, 0.3, 0.6)))
        Q = np.repeat(base[None], len(grid), 0)
        Q[:, idx] = grid
        pxi, oxi = draw_runs(seed, np.arange(n), sc.sim.steps)
        P = len(Q)
        ctrl = drift_law.build({"name": "drift_law", "rest_rate": lam}, sc, tuned=np.repeat(Q, n, axis=0))
        r = rollout(ctrl, sc, seed, np.tile(np.arange(n), P), draws=(np.tile(pxi, (P, 1)), np.tile(oxi, (P, 1, 1))))
        for g, v in zip(grid, r.reward.reshape(P, n).mean(1), strict=True):
            print(f"| {lam:g} | {g[0]:g} | {g[1]:g} | {g[2]:g} | {v:.2f} |")


def force_damping(seed: int = 1001, n: int = 200) -> None:
    """The nonlinear law plus c · d_φ · φ̇ cos φ (or c · d_θ · θ̇ cos θ) once a link falls: drift_law with only that
    one gated correction (w = 1 within a few steps with d_ż), on a grid of c [N·s/rad]."""
    sc = scenario_from_cfg(compose(["controller=drift_law", "disturbance=paper"]))
    names = list(drift_law.TUNED)
    cs = (-4.0, -2.0, 0.0, 2.0, 4.0, 8.0)
    print("\n| gated correction | " + " | ".join(f"c = {c:g}" for c in cs) + " |\n|---|" + "---:|" * len(cs))
    for key in ("corrections.phidot_cos_phi", "corrections.thetadot_cos_theta"):
        Q = np.zeros((len(cs), len(names)))
        Q[:, names.index(key)] = cs
        r = objective(Q, [sc], seed, np.arange(n), {"name": "drift_law"})
        print(f"| {key} (runs 0-{n - 1}, seed {seed}) | " + " | ".join(f"{v:.2f}" for v in r) + " |")


def paired(a: np.ndarray, b: np.ndarray) -> str:
    d = a - b
    h = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
    return f"{d.mean():+.2f} [{d.mean() - h:+.2f}, {d.mean() + h:+.2f}], better on {(d > 0).sum()}/{len(d)}"


def ci(a: np.ndarray) -> str:
    h = 1.96 * a.std(ddof=1) / np.sqrt(len(a))
    return f"{a.mean():.2f} [{a.mean() - h:.2f}, {a.mean() + h:.2f}]"


def verify(seeds=(1002, 1003), n: int = 1000) -> None:
    print("| seed | scenario | runs | nonlinear | drift_law | paired gain (drift_law − nonlinear) |")
    print("|---|---|---:|---:|---:|---|")
    for seed in seeds:
        for scen in ("paper", "no_zdot"):
            r = {}
            for c in ("nonlinear", "drift_law"):
                cfg = compose([f"controller={c}", f"disturbance={scen}", f"seed={seed}"])
                sc = scenario_from_cfg(cfg)
                r[c] = rollout(controller_from_cfg(cfg, sc), sc, seed, np.arange(n)).reward
            print(f"| {seed} | {scen} | {n} | {ci(r['nonlinear'])} | {ci(r['drift_law'])} | "
                  f"{paired(r['drift_law'], r['nonlinear'])} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("part", choices=("diagnose", "observer", "linear", "tune", "scan", "verify"))
    ap.add_argument("--seed", type=int, default=1001)
    ap.add_argument("--runs", type=int, default=250)
    ap.add_argument("--generations", type=int, default=60)
    ap.add_argument("--popsize", type=int, default=16)
    ap.add_argument("--sigma0", type=float, default=0.5)
    ap.add_argument("--cma-seed", type=int, default=1)
    ap.add_argument("--scenarios", default="paper", help="comma-separated disturbance presets averaged (paper,no_zdot)")
    ap.add_argument("--start", choices=("law", "preset"), default="law",
                    help="start from zero coefficients (the nonlinear law) or from conf/controller/drift_law.yaml")
    a = ap.parse_args()
    if a.part == "diagnose":
        diagnose()
    elif a.part == "observer":
        observer()
    elif a.part == "linear":
        linear()
    elif a.part == "tune":
        tune(a.seed, a.runs, a.generations, a.popsize, a.sigma0, a.cma_seed, a.start, a.scenarios)
    elif a.part == "scan":
        scan()
        force_damping()
    else:
        verify()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
