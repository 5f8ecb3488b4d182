"""Summary statistics of a study's rewards, with a bootstrap CI of the mean.

The mean alone hides diverged runs (each scores about −1e7), so the summary also
gives the median, the 5th and 95th percentiles and the diverged count.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def bootstrap_mean_ci(x: np.ndarray, resamples: int, seed: int = 0, level: float = 0.95
                      ) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean; (mean, mean) when undefined (fewer than 2 runs, or all equal).

    The same procedure as ``scipy.stats.bootstrap(method="percentile")`` with the same generator calls
    (``resamples`` index rows drawn at once), which a test checks to round-off. Written out because
    scipy's generic version (and importing scipy.stats) was a large share of a whole ``fipwc mc`` command
    (docs/benchmarks.md).
    """
    x = np.asarray(x, dtype=float)
    if resamples <= 0 or len(x) < 2 or np.all(x == x[0]):
        m = float(np.mean(x)) if len(x) else float("nan")
        return m, m
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    idx = rng.integers(0, len(x), (resamples, len(x)))
    for s in range(0, resamples, 256):  # blocks of rows keep the resampled copy small
        means[s:s + 256] = x[idx[s:s + 256]].mean(axis=-1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.percentile(means, [100 * alpha, 100 * (1 - alpha)])
    return float(lo), float(hi)


def reward_stats(reward: np.ndarray, diverged: np.ndarray, resamples: int = 2000, seed: int = 0) -> dict:
    """Mean, std (sample, ddof=1), median, 5th/95th percentiles, diverged count, 95% bootstrap CI."""
    r = np.asarray(reward, dtype=float)
    lo, hi = bootstrap_mean_ci(r, resamples, seed)
    return {
        "runs": len(r),
        "mean": float(np.mean(r)),
        "std": float(np.std(r, ddof=1)) if len(r) > 1 else 0.0,
        "median": float(np.median(r)),
        "p05": float(np.percentile(r, 5)),
        "p95": float(np.percentile(r, 95)),
        "diverged": int(np.sum(diverged)),
        "ci95_low": lo,
        "ci95_high": hi,
    }


def stability_split(df: pd.DataFrame) -> dict[str, dict]:
    """Reward statistics of the open-loop-stable and -unstable draws separately (``open_loop_stable``):
    about 11% of draws are unstable and carry most of the cost, so a mean alone hides where a controller
    gains. Each part: runs, mean, median, 5th percentile (NaN where a part is empty)."""
    out = {}
    for name, mask in (("stable", df["open_loop_stable"].to_numpy(bool)),
                       ("unstable", ~df["open_loop_stable"].to_numpy(bool))):
        r = df["reward"].to_numpy(float)[mask]
        out[name] = {"runs": int(mask.sum()), "mean": float(r.mean()) if len(r) else float("nan"),
                     "median": float(np.median(r)) if len(r) else float("nan"),
                     "p05": float(np.percentile(r, 5)) if len(r) else float("nan")}
    return out


def study_summary(df: pd.DataFrame, resamples: int = 2000) -> dict:
    """The study's summary dict: identity, reward statistics, and a few magnitude means."""
    s = {
        "study": str(df["study"].iloc[0]), "controller": str(df["controller"].iloc[0]),
        "scenario": str(df["scenario"].iloc[0]), "seed": int(df["seed"].iloc[0]),
        "reward": reward_stats(df["reward"].to_numpy(), df["diverged"].to_numpy(), resamples),
        "open_loop_unstable_runs": int((~df["open_loop_stable"]).sum()),
        "by_open_loop_stability": stability_split(df),
        "mean_saturated_frac": float(df["saturated_frac"].mean()),
        "mean_rms_force": float(df["rms_force"].mean()),
        "median_max_abs_phi_deg": float(df["max_abs_phi_deg"].median()),
        "median_max_abs_theta_deg": float(df["max_abs_theta_deg"].median()),
        "bootstrap_resamples": int(resamples),  # not part of the study's identity: a reuse checks it
    }
    return s


def summary_markdown(s: dict) -> str:
    r = s["reward"]
    lines = [
        f"# Study {s['study']}",
        "",
        f"controller `{s['controller']}`, scenario `{s['scenario']}`, seed {s['seed']}, {r['runs']} runs",
        "",
        "| statistic | reward |",
        "|---|---:|",
        f"| mean | {r['mean']:,.2f} |",
        f"| std | {r['std']:,.2f} |",
        f"| median | {r['median']:,.2f} |",
        f"| 5th percentile | {r['p05']:,.2f} |",
        f"| 95th percentile | {r['p95']:,.2f} |",
        f"| diverged runs | {r['diverged']} |",
        f"| 95% bootstrap CI of the mean | [{r['ci95_low']:,.2f}, {r['ci95_high']:,.2f}] |",
        "",
        *_split_lines(s),
        f"Open-loop unstable draws: {s['open_loop_unstable_runs']}. "
        f"Mean share of saturated steps: {s['mean_saturated_frac']:.3f}. "
        f"Mean RMS force: {s['mean_rms_force']:.3f} N.",
        "",
    ]
    return "\n".join(lines)


def _split_lines(s: dict) -> list[str]:
    split = s.get("by_open_loop_stability")
    if not split:
        return []
    lines = ["| draws | runs | mean | median | 5th percentile |", "|---|---:|---:|---:|---:|"]
    for name in ("stable", "unstable"):
        p = split[name]
        lines.append(f"| open-loop {name} | {p['runs']} | {p['mean']:,.2f} | {p['median']:,.2f} | {p['p05']:,.2f} |")
    return [*lines, ""]
