"""controller=adaptive against the nonlinear law, paired, on 10,000 runs of seed 0 in both of the paper's scenarios.

The adaptive controller (fipwc_cli/controllers/adaptive.py, constants in conf/controller/adaptive.yaml) identifies
each run's k1, k2, b1, b2, b3 and OU samples online and redesigns an LQR on its estimate. Its constants were tuned
on seed 1000 only; the first part of this script reprints those tuning numbers (seed 1000), the second is the
evaluation on seed 0, which no tuning looked at. Until `controller=adaptive` is in the registry the controller is
built here directly: the config is composed with `controller=nonlinear` (the paired baseline) and
`build_adaptive(<conf/controller/adaptive.yaml>, scenario)` makes the adaptive one.

    python docs/experiments/adaptive.py [--runs 10000] [--tune-runs 2000] [--figure PATH]
    (about 3 minutes on one core; log: docs/experiments/adaptive.log; figure: docs/experiments/adaptive_estimates.png)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import yaml

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.config import register_configs
from fipwc_cli.controllers.adaptive import build_adaptive
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.model.linearize import open_loop_stable
from fipwc_cli.model.params import UNCERTAIN
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import variant
from fipwc_cli.validate import compose

HERE = Path(__file__).resolve().parent
CONF = HERE.parents[1] / "conf" / "controller" / "adaptive.yaml"
SCENARIOS = (("no_zdot", "without d_ż (disturbance=no_zdot)"), ("paper", "with d_ż (disturbance=paper, default)"))


def stable_mask(sc, seed: int, runs: np.ndarray) -> np.ndarray:
    """open_loop_stable of each run's drawn plant (the results column of the same name)."""
    return open_loop_stable(sc.uncertainty.apply(sc.plant, draw_runs(seed, runs, 1)[0]))


def timed(ctrl, sc, seed, runs):
    t = time.perf_counter()
    r = rollout(ctrl, sc, seed, runs)
    return r, time.perf_counter() - t


def paired_ci(d: np.ndarray, rng: np.random.Generator, resamples: int = 2000) -> tuple[float, float, float, float]:
    """Mean of the paired differences, its normal-approximation 95% CI half-width, and a bootstrap 95% CI."""
    n = d.size
    half = 1.96 * d.std(ddof=1) / np.sqrt(n)
    boots = np.array([d[rng.integers(0, n, n)].mean() for _ in range(resamples)])
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return float(d.mean()), float(half), float(lo), float(hi)


def compare(label: str, sc, seed: int, runs: np.ndarray, conf: dict, nl, rng) -> dict:
    ad = build_adaptive(conf, sc)
    ra, ta = timed(ad, sc, seed, runs)
    rn, tn = timed(nl, sc, seed, runs)
    st = stable_mask(sc, seed, runs)
    a, b = ra.reward, rn.reward
    m, half, lo, hi = paired_ci(a - b, rng)
    print(f"\n### {label}: seed {seed}, runs 0..{len(runs) - 1} ({st.sum()} open-loop stable, {(~st).sum()} unstable)")
    print("| controller | mean | median | p5 | mean, stable draws | mean, unstable draws | worst | diverged | "
          "saturated | wall s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, r, t in (("adaptive", ra, ta), ("nonlinear", rn, tn)):
        w = r.reward
        print(f"| {name} | {w.mean():.3f} | {np.median(w):.4f} | {np.percentile(w, 5):.3f} | {w[st].mean():.3f} | "
              f"{w[~st].mean():.3f} | {w.min():.1f} | {int(r.diverged.sum())} | {r.saturated_frac.mean():.4f} | "
              f"{t:.1f} |")
    better, worse = (a > b).mean(), (a < b).mean()
    print(f"paired (adaptive − nonlinear): mean Δ = {m:+.3f} (95% CI ±{half:.3f} normal; [{lo:+.3f}, {hi:+.3f}] "
          f"bootstrap); adaptive better in {better:.1%} of runs, worse in {worse:.1%}, tied {(a == b).mean():.1%}; "
          f"better on stable draws {(a > b)[st].mean():.1%}, on unstable draws {(a > b)[~st].mean():.1%}")
    print(f"adaptive: {int((ad.fails > 0).sum())} runs with a failed redesign; "
          f"{int(ad.latched.sum())} runs handed to the nonlinear law by the drift rule")
    return {"adaptive": ra, "nonlinear": rn, "stable": st}


def figure(path: Path, sc, conf: dict, seed: int, res: dict) -> None:
    """Estimates ±2σ against the truth for a representative open-loop-unstable run (the one whose adaptive cost
    is the median over the unstable draws)."""
    import matplotlib

    matplotlib.use("Agg")

    import pandas as pd

    from fipwc_cli.report.figures import parameter_estimates

    ra, st = res["adaptive"], res["stable"]
    unst = np.flatnonzero(~st)
    i = int(unst[np.argsort(ra.reward[unst])[len(unst) // 2]])
    ad = build_adaptive(conf, sc)
    ad.record = True
    r = rollout(ad, sc, seed, np.array([i]))
    th = np.array(ad.history["theta"])[:, 0]
    sd = np.array(ad.history["std"])[:, 0]
    est = pd.DataFrame({"t": sc.sim.dt * np.arange(th.shape[0]), **{nm: th[:, j] for j, nm in enumerate(UNCERTAIN)},
                        **{f"{nm}_std": sd[:, j] for j, nm in enumerate(UNCERTAIN)}})
    parameter_estimates(est, {nm: float(r.params[nm][0]) for nm in UNCERTAIN},
                        {nm: float(ad.nominal[j]) for j, nm in enumerate(UNCERTAIN)},
                        [s * sc.sim.dt for s in ad.schedule],
                        f"adaptive controller, seed {seed} run {i} (open-loop unstable), {SCEN_LABEL}\n"
                        f"cost {ra.reward[i]:.2f} (nonlinear law {res['nonlinear'].reward[i]:.2f})", path)
    truth = ", ".join(f"{n}={float(r.params[n][0]):.4g}" for n in UNCERTAIN)
    print(f"\nfigure: {path.name}: seed {seed} run {i}, cost {ra.reward[i]:.3f} vs nonlinear "
          f"{res['nonlinear'].reward[i]:.3f}; truth {truth}")


SCEN_LABEL = "without d_ż"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10000)
    ap.add_argument("--tune-runs", type=int, default=2000)
    ap.add_argument("--figure", type=Path, default=HERE / "adaptive_estimates.png")
    a = ap.parse_args()
    register_configs()
    cfg = compose(["controller=nonlinear"])
    sc = scenario_from_cfg(cfg)
    nl = controller_from_cfg(cfg, sc)
    conf = yaml.safe_load(CONF.read_text())
    rng = np.random.default_rng(0)
    print(f"controller config: {CONF.relative_to(HERE.parents[1])}: "
          + ", ".join(f"{k}={v}" for k, v in conf.items() if k != "name"))
    print(f"\n## Tuning numbers: seed 1000 (the tuning seed), runs 0..{a.tune_runs - 1}")
    print("The constants were chosen on seed 1000 only (schedule, before_design, drift_handover, iterations, "
          "handover_angle, feedforward, meas_std); no constant was chosen by looking at seed 0 (a 300-run smoke "
          "test of this script touched seed 0 once the constants were set; nothing was changed after it).")
    for name, label in SCENARIOS:
        compare(label, variant(sc, name), 1000, np.arange(a.tune_runs), conf, nl, rng)
    print(f"\n## Evaluation: seed 0, runs 0..{a.runs - 1}")
    res = {}
    for name, label in SCENARIOS:
        res[name] = compare(label, variant(sc, name), 0, np.arange(a.runs), conf, nl, rng)
    if a.figure:
        figure(a.figure, variant(sc, "no_zdot"), conf, 0, res["no_zdot"])


if __name__ == "__main__":
    main()
