"""A learned method over several training seeds, from Parquet studies only (Agarwal et al. 2021's statistics).

Each seed's policy is scored on the same Monte Carlo runs (common random numbers) as the classical rows, so
every comparison below is paired. Per method and scenario:

* the per-seed means of the episode reward;
* the IQM over seeds (the mean of the middle 50%, :func:`scipy.stats.trim_mean` at 25%) with a 95% stratified
  bootstrap CI (seeds resampled with replacement within each scenario, percentile interval), as rliable's
  ``get_interval_estimates(..., aggregate_iqm)`` computes it;
* the worst and the best seed's mean, and the shipped seed's rank among them;
* the share of seeds beating PD in a paired test (the 95% bootstrap CI of the per-run difference lies above 0);
* the probability of improvement P(X > Y) over the nonlinear law and over PD (rliable's definition: the
  Mann–Whitney statistic of the seeds' means against the baseline's, ties counted half), with a bootstrap CI
  over seeds;
* the median training wall time (``train_info.json``);
* each seed's median reward, PD's mean and median, and the share of seeds whose mean and median both beat PD's
  (a point comparison: the median run is the typical run, which a mean dominated by falls can hide).

rliable itself is not used: its 1.2 release pins ``arch<8``, and arch 7 fails to import beside pandas 3
(``deprecate_kwarg() missing ... 'new_arg_name'``), while arch 8+ rejects rliable's bootstrap calls. The few
lines below follow its definitions.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import trim_mean

from fipwc_cli.results.summary import bootstrap_mean_ci

COLUMNS = ["method", "scenario", "n_seeds", "iqm", "ci_low", "ci_high", "worst_seed_mean", "best_seed_mean",
           "share_seeds_beating_pd", "poi_vs_nonlinear", "poi_vs_nonlinear_ci", "poi_vs_pd", "poi_vs_pd_ci",
           "median_train_wall_s", "shipped_seed_rank", "seed_means", "seed_medians", "pd_mean", "pd_median",
           "share_seeds_beating_pd_mean_and_median"]


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of ``x`` (rliable's ``aggregate_iqm``)."""
    return float(trim_mean(np.asarray(x, dtype=float), proportiontocut=0.25))


def bootstrap_ci(x: np.ndarray, stat, reps: int = 2000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of ``stat`` over the entries of ``x`` (the seeds of one scenario: a stratified
    bootstrap with one stratum)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        v = float(stat(x))
        return v, v
    rng = np.random.default_rng(seed)
    vals = np.array([stat(x[rng.integers(0, len(x), len(x))]) for _ in range(reps)])
    a = (1 - level) / 2
    lo, hi = np.percentile(vals, [100 * a, 100 * (1 - a)])
    return float(lo), float(hi)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) + ½ P(X = Y) for X drawn from ``x`` and Y from ``y`` (the Mann–Whitney U statistic over
    len(x)·len(y), as rliable's ``probability_of_improvement`` for one task)."""
    x, y = np.asarray(x, dtype=float)[:, None], np.asarray(y, dtype=float)[None, :]
    return float(np.mean((x > y) + 0.5 * (x == y)))


def aggregate(df: pd.DataFrame, methods: dict[str, list[dict]], reps: int = 2000) -> pd.DataFrame:
    """One row per method and scenario (module docstring). ``methods[m]`` lists the seeds' studies:
    ``{"label": ..., "seed": ..., "train_wall_s": ..., "shipped": bool}``; ``df`` holds every study's runs, PD's
    (label ``pd``) and the nonlinear law's (label ``nonlinear``) included where they were run."""
    rows = []
    for m, seeds in methods.items():
        labels = [s["label"] for s in seeds]
        for scen, g in df[df["controller"].isin([*labels, "pd", "nonlinear"])].groupby("scenario", sort=False):
            wide = g.pivot(index="run", columns="controller", values="reward")
            have = [s for s in seeds if s["label"] in wide.columns]
            if not have:
                continue
            means = np.array([wide[s["label"]].mean() for s in have])
            medians = np.array([wide[s["label"]].median() for s in have])
            lo, hi = bootstrap_ci(means, iqm, reps)
            row = {"method": m, "scenario": scen, "n_seeds": len(have), "iqm": iqm(means), "ci_low": lo,
                   "ci_high": hi, "worst_seed_mean": float(means.min()), "best_seed_mean": float(means.max()),
                   "seed_means": " ".join(f"{s['seed']}:{v:.2f}" for s, v in zip(have, means, strict=True)),
                   "seed_medians": " ".join(f"{s['seed']}:{v:.2f}" for s, v in zip(have, medians, strict=True))}
            if "pd" in wide.columns:
                beats = [bootstrap_mean_ci((wide[s["label"]] - wide["pd"]).to_numpy(), reps)[0] > 0 for s in have]
                row["share_seeds_beating_pd"] = float(np.mean(beats))
                row["pd_mean"], row["pd_median"] = float(wide["pd"].mean()), float(wide["pd"].median())
                row["share_seeds_beating_pd_mean_and_median"] = float(np.mean(
                    (means > row["pd_mean"]) & (medians > row["pd_median"])))
            for base in ("nonlinear", "pd"):
                if base in wide.columns:
                    b = np.array([wide[base].mean()])
                    row[f"poi_vs_{base}"] = probability_of_improvement(means, b)
                    ci = bootstrap_ci(means, lambda v, b=b: probability_of_improvement(v, b), reps)
                    row[f"poi_vs_{base}_ci"] = f"[{ci[0]:.2f}, {ci[1]:.2f}]"
            walls = [s["train_wall_s"] for s in have if s.get("train_wall_s") is not None]
            row["median_train_wall_s"] = float(np.median(walls)) if walls else np.nan
            shipped = [i for i, s in enumerate(have) if s.get("shipped")]
            if shipped:  # 1 = the best seed
                row["shipped_seed_rank"] = f"{int((means > means[shipped[0]]).sum()) + 1} of {len(have)}"
            rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS)


def markdown(t: pd.DataFrame) -> str:
    shown = ["method", "scenario", "n_seeds", "iqm", "ci_low", "ci_high", "worst_seed_mean", "best_seed_mean",
             "share_seeds_beating_pd", "poi_vs_nonlinear", "poi_vs_pd", "median_train_wall_s", "shipped_seed_rank"]
    lines = ["| " + " | ".join(shown) + " |", "|" + "---|" * len(shown)]
    for _, r in t.iterrows():
        cells = []
        for c in shown:
            v = r[c]
            cells.append(f"{v:,.2f}" if isinstance(v, float) and np.isfinite(v) else ("" if isinstance(v, float)
                                                                                          else str(v)))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Per-seed means (seed:mean):", ""]
    lines += [f"- {r['method']} / {r['scenario']}: {r['seed_means']}" for _, r in t.iterrows()]
    lines += ["", "Per-seed medians (seed:median), and PD's mean and median on the same runs:", ""]
    lines += [f"- {r['method']} / {r['scenario']}: {r['seed_medians']} (PD: mean {r['pd_mean']:.2f}, median "
              f"{r['pd_median']:.2f}; seeds beating both: {r['share_seeds_beating_pd_mean_and_median']:.0%})"
              if isinstance(r["pd_mean"], float) and np.isfinite(r["pd_mean"]) else
              f"- {r['method']} / {r['scenario']}: {r['seed_medians']}" for _, r in t.iterrows()]
    return "\n".join(lines) + "\n"


def performance_profile(df: pd.DataFrame, methods: dict[str, list[dict]], path, names: dict[str, str] | None = None,
                        reps: int = 500):
    """The share of episodes scoring above τ, per method (averaged over its seeds, with a 95% bootstrap band over
    seeds) and per baseline, one panel per scenario (Agarwal et al.'s performance profile, with the MC runs as
    the episodes)."""
    from fipwc_cli.report.figures import PAPER_SIZE, _save, _scenario_title, plt

    names = names or {}
    scen = list(dict.fromkeys(df["scenario"]))
    fig, axes = plt.subplots(1, len(scen), figsize=(PAPER_SIZE[0] * 0.85 * len(scen), PAPER_SIZE[1] * 1.2),
                             squeeze=False, sharey=True)
    for ax, s in zip(axes[0], scen, strict=True):
        g = df[df["scenario"] == s]
        lo_r = np.percentile(g["reward"], 1)
        tau = -np.logspace(np.log10(max(1e-3, -g["reward"].max())), np.log10(max(1.0, -lo_r)), 200)[::-1]
        for m, seeds in methods.items():
            curves = np.array([(g[g["controller"] == sd["label"]]["reward"].to_numpy()[:, None] > tau).mean(0)
                               for sd in seeds if (g["controller"] == sd["label"]).any()])
            if not len(curves):
                continue
            rng = np.random.default_rng(0)
            boot = np.array([curves[rng.integers(0, len(curves), len(curves))].mean(0) for _ in range(reps)])
            line, = ax.plot(-tau, curves.mean(0), lw=2, label=f"{m} ({len(curves)} seeds)")
            ax.fill_between(-tau, *np.percentile(boot, [2.5, 97.5], axis=0), color=line.get_color(), alpha=0.25)
        for base, ls in (("nonlinear", "--"), ("pd", ":"), ("adaptive", "-.")):
            r = g[g["controller"] == base]["reward"].to_numpy()
            if len(r):
                ax.plot(-tau, (r[:, None] > tau).mean(0), ls=ls, color="k", lw=1.2, label=names.get(base, base))
        ax.set_xscale("log")
        ax.set(xlabel="cost threshold τ (−reward, log scale)", title=_scenario_title(s))
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("share of episodes with cost < τ")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7, bbox_to_anchor=(0.5, 0.0))
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return _save(fig, path)
