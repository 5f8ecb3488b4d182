"""Reproducible search for PD gains (the paper gives none): the fit to the paper's PD rows.

**The default gains** (``conf/controller/pd.yaml``, the mean-reward target) are tuned by ``fipwc tune pd``
(:mod:`fipwc_cli.tune`; Optuna, stored and resumable): the mean episode reward averaged over the paper's
two scenarios on 200 runs of tuning seed 1000, F_max = 20 N. The Nelder-Mead search that found them
(formerly ``--target mean`` of this script) is ``fipwc tune pd tune.sampler=nelder_mead``, so there is one
way to tune; ``--target mean`` now says so and exits.

**Paper target** (``--target paper``; ``conf/controller/pd_paper_fit.yaml``, docs/pd_paper_fit.md). This is
the one place where numbers are deliberately fitted to the paper's: it asks which reading of the paper, if
any, lets a PD law reproduce the paper's two PD rows of Table 1.

1. Target: mean ``M_s`` and standard deviation ``S_s`` of the episode reward in both scenarios
   ``s ∈ {no_zdot, paper}`` (default: the paper's −111.72 ± 183.52 without d_ż and
   −79,005.72 ± 132,957.99 with it; ``--row SCEN=MEAN,STD`` replaces them, and both scenarios are needed).
2. Loss (least squares on log scale, dimensionless):
   ``J(g) = Σ_s [ln(|m_s(g)| / |M_s|)]² + [ln(s_s(g) / S_s)]²`` with ``m_s, s_s`` our mean and sample std
   (ddof = 1) over the tuning runs. A factor of 2 on one number is ``(ln 2)² ≈ 0.48``.
3. Search: Nelder-Mead over the six gains from the starts in ``PAPER_STARTS``, at most ``--maxfev``
   evaluations each, on runs ``0..runs-1`` of tuning seed 1000 (the same random draws for every evaluation).
4. Evaluation: the best gains on ``--eval-runs`` runs of seed 0 (the evaluation seed), the same four numbers
   and residuals ``ln(ours / paper's)``.
5. Readings: repeated under each combination of ``--sigma-is`` (σ as diffusion coefficient or stationary
   std), ``--spread`` ("covariance of 50 %" as std or variance) and ``--F-max`` (20 N or none): 8 readings.

The search uses the batch MC engine, so each objective evaluation is a real
MC study on the tuning set.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from dataclasses import dataclass

import numpy as np

from fipwc_cli.controllers.linear import PDGains, pd
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.errors import FipwcError
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.scenario import Scenario, variant
from fipwc_cli.transition import RewardSpec

NAMES = ("kp_phi", "kd_phi", "kp_theta", "kd_theta", "kp_z", "kd_z")


def scenarios(F_max: float | None = 20.0, sigma_is: str = "diffusion", spread: str = "std",
              duration: float = 10.0) -> list[Scenario]:
    """The paper's two scenarios ``[paper (all disturbances), no_zdot]`` under one reading."""
    sc = Scenario(PlantParams(), dataclasses.replace(OUDisturbance(), sigma_is=sigma_is), Uncertainty(spread=spread),
                  SimParams(duration=duration, F_max=F_max), RewardSpec())
    return [variant(sc, name) for name in SCENARIOS]  # the one definition of the variants


# ---------------------------------------------------------------------------------------------
# --target paper: fit the six gains to the paper's two PD rows (module docstring)
# ---------------------------------------------------------------------------------------------

SCENARIOS = ("paper", "no_zdot")
"""Scenario names in the order :func:`scenarios` returns them."""
ROW_ORDER = ("no_zdot", "paper")
"""Order of the paper's PD rows in Table 1, and of the residuals."""

PAPER_STARTS = (
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # zero force
    (-1.013, -0.05049, -0.4204, 0.1046, 0.06849, -0.6124),  # the tuned PD (conf/controller/pd.yaml)
    (5.0, 0.5, 0.0, 0.0, 0.0, 0.0),  # towards the lean on φ only (a hand-picked start)
    (5.0, 0.5, 5.0, 0.5, -1.0, -1.0),  # towards the lean on both angles, cart held
    (81.92, 0.63534, 1.4749, 3.3182, -12.002, -3.0417),  # the textbook pole placement (pd_textbook)
)
"""Nelder-Mead starts ``[kp_phi, kd_phi, kp_theta, kd_theta, kp_z, kd_z]`` (none of them from the paper)."""
STEP = np.array([2.0, 0.2, 2.0, 0.2, 1.0, 1.0])
"""Initial simplex edge per gain [N/rad, N·s/rad, N/rad, N·s/rad, N/m, N·s/m]; at least 25 % of the start."""
EVAL_CHUNK = 2000


class TargetError(FipwcError, ValueError):
    """A fit target that cannot be fitted (a scenario missing, a non-positive std, ...); one line."""


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's open choices: σ of the OU processes, the parameter spread, the force limit."""

    sigma_is: str = "diffusion"  # diffusion | stationary_std
    spread: str = "std"  # std | variance
    F_max: float | None = 20.0  # N; None: no limit

    @property
    def label(self) -> str:
        lim = "none" if self.F_max is None else f"{self.F_max:g} N"
        return f"σ {self.sigma_is} / spread {self.spread} / F_max {lim}"

    @property
    def overrides(self) -> str:
        lim = "null" if self.F_max is None else f"{self.F_max:g}"
        return f"disturbance.sigma_is={self.sigma_is} uncertainty.spread={self.spread} sim.F_max={lim}"


def readings(sigma_is=("diffusion", "stationary_std"), spread=("std", "variance"), F_max=(20.0, None)
             ) -> list[Reading]:
    """Every combination (default: the 8 readings)."""
    return [Reading(a, b, c) for a, b, c in itertools.product(sigma_is, spread, F_max)]


def paper_target() -> dict[str, tuple[float, float]]:
    """The paper's PD rows of Table 1: scenario → (mean, std)."""
    from fipwc_cli.report.tables import PAPER_TABLE1  # the one copy of the paper's numbers

    return {s: PAPER_TABLE1[("pd", s)] for s in ROW_ORDER}


def check_target(rows: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    """``rows`` if it gives a finite non-zero mean and a positive std for both scenarios, else :class:`TargetError`."""
    missing = [s for s in ROW_ORDER if s not in rows]
    unknown = sorted(set(rows) - set(ROW_ORDER))
    if unknown:
        raise TargetError(f"unknown scenario(s) {unknown} in the fit target; the PD rows are {list(ROW_ORDER)}")
    if missing:
        have = [s for s in ROW_ORDER if s in rows]
        raise TargetError(f"a fit target needs both scenarios (no_zdot and paper), got only {have}: "
                          f"add --row {missing[0]}=MEAN,STD")
    for s, (m, sd) in rows.items():
        if not (np.isfinite(m) and m != 0 and np.isfinite(sd) and sd > 0):
            raise TargetError(f"fit target {s}: the mean must be a non-zero number and the std a positive "
                              f"number, got {m}, {sd}")
    return {s: (float(rows[s][0]), float(rows[s][1])) for s in ROW_ORDER}


def pd_stats(g, scs: list[Scenario], seed: int, runs: np.ndarray, draws=None) -> dict[str, tuple[float, float]]:
    """Scenario → (mean, sample std) of the episode reward of PD gains ``g`` on ``runs`` of study ``seed``."""
    c = pd(PDGains(**dict(zip(NAMES, map(float, g), strict=True))))
    out = {}
    for name, sc in zip(SCENARIOS, scs, strict=True):
        r = rollout(c, sc, seed, runs, draws=draws).reward
        out[name] = (float(r.mean()), float(r.std(ddof=1)))
    return out


def residuals(stats: dict[str, tuple[float, float]], target: dict[str, tuple[float, float]]) -> np.ndarray:
    """``[ln(|m|/|M|), ln(s/S)]`` per scenario in ROW_ORDER (4,): 0 is a perfect match, ±ln 2 a factor of 2."""
    tiny = 1e-300
    out = []
    for s in ROW_ORDER:
        (m, sd), (M, S) = stats[s], target[s]
        out += [np.log(max(abs(m), tiny) / abs(M)), np.log(max(sd, tiny) / S)]
    return np.asarray(out)


def fit_loss(res: np.ndarray) -> float:
    """``J = Σ rᵢ²`` (module docstring); non-finite residuals score 1e300."""
    v = float(np.sum(np.square(res)))
    return v if np.isfinite(v) else 1e300


@dataclass
class FitResult:
    reading: Reading
    gains: np.ndarray  # (6,) in NAMES order
    tune_loss: float
    eval_stats: dict[str, tuple[float, float]]
    eval_residuals: np.ndarray  # (4,) ln(ours / paper's), ROW_ORDER × (mean, std)
    nfev: int
    seconds: float

    @property
    def eval_loss(self) -> float:
        return fit_loss(self.eval_residuals)

    @property
    def worst_factor(self) -> float:
        """The largest ratio ours/paper's (or its inverse) among the four numbers on the evaluation seed."""
        return float(np.exp(np.max(np.abs(self.eval_residuals))))

    @property
    def within_factor_2(self) -> bool:
        return bool(np.all(np.abs(self.eval_residuals) <= np.log(2.0)))


def evaluate_stats(g, scs: list[Scenario], seed: int, runs: int) -> dict[str, tuple[float, float]]:
    """As :func:`pd_stats` on runs ``0..runs-1``, simulated in chunks (the same numbers as one batch)."""
    c = pd(PDGains(**dict(zip(NAMES, map(float, g), strict=True))))
    out = {}
    for name, sc in zip(SCENARIOS, scs, strict=True):
        r = np.concatenate([rollout(c, sc, seed, np.arange(a, min(a + EVAL_CHUNK, runs))).reward
                            for a in range(0, runs, EVAL_CHUNK)])
        out[name] = (float(r.mean()), float(r.std(ddof=1)))
    return out


def check_budget(runs: int, maxfev: int, eval_runs: int) -> None:
    """Tuning and evaluation need at least 2 runs (a std), and a search at least one evaluation."""
    if runs < 2 or eval_runs < 2 or maxfev < 1:
        raise TargetError(f"--runs and --eval-runs must be >= 2 and --maxfev >= 1, got {runs}, {eval_runs}, "
                          f"{maxfev}; pass e.g. --runs 150 --maxfev 100 --eval-runs 2000")


def fit_paper(reading: Reading, target: dict[str, tuple[float, float]] | None = None, seed: int = 1000,
              runs: int = 150, maxfev: int = 100, eval_seed: int = 0, eval_runs: int = 2000,
              duration: float = 10.0, starts=PAPER_STARTS, log=None) -> FitResult:
    """Fit the six PD gains to ``target`` (default: the paper's PD rows) under ``reading`` (module docstring).

    Deterministic: the same arguments give the same gains and numbers, bit for bit.
    """
    from scipy.optimize import minimize

    from fipwc_cli.disturbances import draw_runs

    target = check_target(paper_target() if target is None else target)
    check_budget(runs, maxfev, eval_runs)
    scs = scenarios(reading.F_max, reading.sigma_is, reading.spread, duration)
    r = np.arange(runs)
    draws = draw_runs(seed, r, scs[0].sim.steps)  # one draw serves every evaluation (common random numbers)
    nfev = 0

    def J(g: np.ndarray) -> float:
        nonlocal nfev
        nfev += 1
        return fit_loss(residuals(pd_stats(g, scs, seed, r, draws), target))

    t0 = time.perf_counter()
    best_g, best_v = None, np.inf
    for x0 in starts:
        x0 = np.asarray(x0, dtype=float)
        simplex = x0 + np.vstack([np.zeros(6), np.diag(np.maximum(STEP, 0.25 * np.abs(x0)))])
        res = minimize(J, x0, method="Nelder-Mead",
                       options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-6, "initial_simplex": simplex})
        if log is not None:
            print(f"  start {np.round(x0, 4).tolist()}: J {res.fun:.4f} at {np.round(res.x, 4).tolist()} "
                  f"({res.nfev} evals)", file=log, flush=True)
        if res.fun < best_v:
            best_g, best_v = np.asarray(res.x, dtype=float), float(res.fun)
    ev = evaluate_stats(best_g, scs, eval_seed, eval_runs)
    return FitResult(reading, best_g, best_v, ev, residuals(ev, target), nfev, time.perf_counter() - t0)


def _num(v: float) -> str:
    return f"{v:,.2f}" if abs(v) < 1e6 else f"{v:.3e}"


def results_table(results: list[FitResult], target: dict[str, tuple[float, float]]) -> str:
    """Markdown: reading → fitted gains → our four numbers on the evaluation seed beside the paper's → residual."""
    head = ("| reading | kp_φ | kd_φ | kp_θ | kd_θ | kp_z | kd_z | mean no d_ż | std no d_ż | mean d_ż | std d_ż "
            "| ln(ours/paper): mean, std no d_ż; mean, std d_ż | J seed 0 | J tuning | worst factor | all ≤ 2× |")
    lines = [head, "|---" + "|---:" * 15 + "|"]
    M = [target["no_zdot"][0], target["no_zdot"][1], target["paper"][0], target["paper"][1]]
    lines.append("| **paper** | | | | | | | " + " | ".join(f"**{_num(v)}**" for v in M) + " | | | | | |")
    for f in results:
        ev = f.eval_stats
        nums = [ev["no_zdot"][0], ev["no_zdot"][1], ev["paper"][0], ev["paper"][1]]
        lines.append(f"| {f.reading.label} | " + " | ".join(f"{g:.4g}" for g in f.gains) + " | "
                     + " | ".join(_num(v) for v in nums) + " | "
                     + ", ".join(f"{x:+.2f}" for x in f.eval_residuals)
                     + f" | {f.eval_loss:.3f} | {f.tune_loss:.3f} | {f.worst_factor:.3g} | "
                     + ("yes" if f.within_factor_2 else "no") + " |")
    return "\n".join(lines) + "\n"


def _parse_rows(items: list[str]) -> dict[str, tuple[float, float]]:
    rows = {}
    for it in items:
        scen, _, vals = it.partition("=")
        parts = vals.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            rows[scen.strip()] = (float(parts[0]), float(parts[1]))
        except ValueError:
            raise TargetError(f"--row must be SCENARIO=MEAN,STD (e.g. no_zdot=-111.72,183.52), got {it!r}") from None
    return rows


def _parse_list(text: str, key: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    vals = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [v for v in vals if v not in allowed]
    if bad or not vals:
        raise TargetError(f"--{key} takes a comma list of {list(allowed)}, got {text!r}")
    return vals


def _parse_limits(text: str) -> tuple[float | None, ...]:
    out: list[float | None] = []
    for v in (v.strip() for v in text.split(",") if v.strip()):
        if v.lower() in ("none", "null"):
            out.append(None)
            continue
        try:
            f = float(v)
        except ValueError:
            f = float("nan")
        if not (np.isfinite(f) and f > 0):
            raise TargetError(f"--F-max takes positive numbers of newtons or none, got {v!r} (e.g. --F-max 20,none)")
        out.append(f)
    if not out:
        raise TargetError(f"--F-max takes positive numbers of newtons or none, got {text!r}")
    return tuple(out)


def run_paper_fit(a, out=sys.stdout) -> list[FitResult]:
    """The ``--target paper`` sweep over readings, logged to ``out``; returns the results."""
    target = check_target(_parse_rows(a.row) if a.row else paper_target())
    rds = readings(_parse_list(a.sigma_is, "sigma-is", ("diffusion", "stationary_std")),
                   _parse_list(a.spread, "spread", ("std", "variance")), _parse_limits(a.F_max))
    runs = 150 if a.runs is None else a.runs
    maxfev = 100 if a.maxfev is None else a.maxfev
    check_budget(runs, maxfev, a.eval_runs)
    if not (np.isfinite(a.duration) and a.duration > 0):
        raise TargetError(f"--duration must be a positive number of seconds, got {a.duration}")
    print(f"fit to {target} on {runs} runs of tuning seed {a.seed}, Nelder-Mead from {len(PAPER_STARTS)} starts "
          f"(<= {maxfev} evaluations each), evaluated on {a.eval_runs} runs of seed {a.eval_seed}", file=out)
    results = []
    for rd in rds:
        print(f"\nreading {rd.label}  ({rd.overrides})", file=out, flush=True)
        f = fit_paper(rd, target, seed=a.seed, runs=runs, maxfev=maxfev, eval_seed=a.eval_seed,
                      eval_runs=a.eval_runs, duration=a.duration, log=out)
        ev = f.eval_stats
        print(f"  best J {f.tune_loss:.4f} (tuning) at {dict(zip(NAMES, np.round(f.gains, 4).tolist(), strict=True))}",
              file=out)
        print(f"  seed {a.eval_seed}: no d_ż {ev['no_zdot'][0]:,.2f} ± {ev['no_zdot'][1]:,.2f}, d_ż "
              f"{ev['paper'][0]:,.2f} ± {ev['paper'][1]:,.2f}; ln ratios {np.round(f.eval_residuals, 3).tolist()}, "
              f"J {f.eval_loss:.4f}, worst factor {f.worst_factor:.3g} ({f.nfev} evals, {f.seconds:.0f} s)",
              file=out, flush=True)
        results.append(f)
    print("\n" + results_table(results, target), file=out)
    best = min(results, key=lambda f: f.eval_loss)
    verdict = "within" if best.within_factor_2 else "NOT within"
    print(f"best reading on seed {a.eval_seed}: {best.reading.label} (J {best.eval_loss:.4f}, worst factor "
          f"{best.worst_factor:.3g}: {verdict} a factor of 2 on all four numbers); needs {best.reading.overrides}",
          file=out)
    print("conf/controller/pd_paper_fit.yaml gains:", file=out)
    for n, x in zip(NAMES, best.gains, strict=True):
        print(f"  {n}: {x:.5g}", file=out)
    return results


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--target", choices=("mean", "paper"), default="mean",
                    help="paper: fit the paper's PD rows; mean (retired): use `fipwc tune pd`")
    ap.add_argument("--seed", type=int, default=1000, help="tuning study seed (disjoint from evaluation)")
    ap.add_argument("--runs", type=int, default=None, help="runs per scenario in the tuning set (200; paper: 150)")
    ap.add_argument("--maxfev", type=int, default=None, help="objective evaluations per start (120; paper: 100)")
    ap.add_argument("--row", action="append", default=[], metavar="SCEN=MEAN,STD",
                    help="paper target: replace the paper's PD rows (give both no_zdot and paper)")
    ap.add_argument("--sigma-is", default="diffusion,stationary_std", help="paper target: readings of σ")
    ap.add_argument("--spread", default="std,variance", help="paper target: readings of the parameter spread")
    ap.add_argument("--F-max", dest="F_max", default="20,none", help="paper target: force limits [N] or none")
    ap.add_argument("--eval-seed", type=int, default=0, help="paper target: evaluation study seed")
    ap.add_argument("--eval-runs", type=int, default=2000, help="paper target: evaluation runs per scenario")
    ap.add_argument("--duration", type=float, default=10.0, help="paper target: episode length [s]")
    a = ap.parse_args(argv)
    if a.target == "paper":
        try:
            run_paper_fit(a)
        except (TargetError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
        return
    print("error: the mean-reward PD tuning is `fipwc tune pd` (Optuna; `tune.sampler=nelder_mead` is this "
          "script's former Nelder-Mead search); this script keeps --target paper", file=sys.stderr)
    raise SystemExit(2)


if __name__ == "__main__":
    main()
