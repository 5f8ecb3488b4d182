"""Matplotlib figures of single episodes and of Monte Carlo reward distributions.

Inputs are trajectory tables (:mod:`fipwc_cli.sim.episode`) or results tables
(:mod:`fipwc_cli.results.schema`) read from Parquet. Angles are plotted in
degrees, positions in metres, forces in newtons.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from fipwc_cli.frame import geometry
from fipwc_cli.model.params import PlantParams

PAPER_SIZE = (6.4, 3.6)  # inches: readable at a journal column's width


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=150, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def fall_note(traj: pd.DataFrame) -> str | None:
    """A caption for an episode whose pendulum falls over (|φ| or |θ| beyond 90°), or None if it stays up.

    The representative run of a study (reward closest to its mean) often falls: with d_ż most runs do, so a
    reader would otherwise take a swung-over pendulum for a plotting error."""
    ang = np.degrees(np.maximum(np.abs(traj["phi"].to_numpy()), np.abs(traj["theta"].to_numpy())))
    over = np.flatnonzero(ang > 90.0)
    if not len(over):
        return None
    return (f"the pendulum falls over at t = {traj['t'].iloc[over[0]]:.2f} s "
            f"(|φ| or |θ| beyond 90°, up to {ang.max():,.0f}°)")


def _note(ax, traj: pd.DataFrame, extra: str = "") -> None:
    """The fall note (and any ``extra`` line) under the axes, off the data."""
    lines = [t for t in (fall_note(traj), extra) if t]
    if lines:
        ax.annotate("\n".join(lines), xy=(0, 0), xycoords="axes fraction", xytext=(0, -34),
                    textcoords="offset points", fontsize=7, color="darkred", va="top", ha="left")


def angles(traj: pd.DataFrame, title: str, path: Path) -> Path:
    """Pendulum midpoint (φ) and tip (θ) angles over time, in degrees (the paper's Figs 5, 8)."""
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(traj["t"], np.degrees(traj["phi"]), label="midpoint φ")
    ax.plot(traj["t"], np.degrees(traj["theta"]), label="tip θ")
    ax.set(xlabel="time [s]", ylabel="angle [deg]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    _note(ax, traj)
    return _save(fig, path)


def force(traj: pd.DataFrame, title: str, path: Path, F_max: float | None = None) -> Path:
    """Applied cart force over time [N] (the paper's Figs 6, 9)."""
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(traj["t"], traj["force"], color="tab:red", lw=0.8)
    if F_max is not None:
        for s in (-1, 1):
            ax.axhline(s * F_max, color="gray", ls="--", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="force F [N]", title=title)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def motion(traj: pd.DataFrame, plant: PlantParams, title: str, path: Path, snapshots: int = 12) -> Path:
    """2D motion of cart, beam midpoint and tip: paths plus pendulum snapshots (Figs 7, 10, 11)."""
    x = traj[["z", "zdot", "phi", "phidot", "theta", "thetadot"]].to_numpy()
    g = geometry(x, plant)
    fig, ax = plt.subplots(figsize=PAPER_SIZE)
    ax.plot(g["cart"][:, 0], g["cart"][:, 1], color="tab:blue", lw=0.8, label="cart")
    ax.plot(g["mid"][:, 0], g["mid"][:, 1], color="tab:orange", lw=0.8, label="midpoint")
    ax.plot(g["tip"][:, 0], g["tip"][:, 1], color="tab:red", lw=0.8, label="tip")
    idx = np.linspace(0, len(x) - 1, snapshots).astype(int)
    for k, i in enumerate(idx):
        a = 0.25 + 0.75 * k / max(1, len(idx) - 1)
        pts = np.array([g["cart"][i], g["mid"][i], g["tip"][i]])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color="k", alpha=a, lw=1, ms=2,
                label="pendulum snapshots (faint: early)" if k == 0 else None)
    ax.set(xlabel="horizontal position [m]", ylabel="height [m]", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    t = traj["t"].to_numpy()
    dt_snap = float(t[idx[1]] - t[idx[0]]) if len(idx) > 1 else 0.0
    _note(ax, traj, f"snapshots every {dt_snap:.2f} s from t = {t[idx[0]]:.2f} s to {t[idx[-1]]:.2f} s, "
                    f"from faint (early) to dark (late)")
    return _save(fig, path)


def disturbances(traj: pd.DataFrame, title: str, path: Path) -> Path:
    """OU disturbance histories: cart (m/s) and pendulum rates (deg/s) (the paper's Figs 3-4)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(PAPER_SIZE[0], PAPER_SIZE[1] * 1.5), sharex=True)
    a1.plot(traj["t"], traj["d_zdot"], color="tab:blue")
    a1.set(ylabel="d_ż [m/s]", title=title)
    a2.plot(traj["t"], np.degrees(traj["d_phidot"]), label="d_φ̇")
    a2.plot(traj["t"], np.degrees(traj["d_thetadot"]), label="d_θ̇")
    a2.set(xlabel="time [s]", ylabel="rate disturbance [deg/s]")
    a2.legend()
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return _save(fig, path)


def gif(traj: pd.DataFrame, plant: PlantParams, path: Path, stride: int = 5, dt: float = 0.01) -> Path:
    """Animated GIF of the episode (every ``stride``-th step), drawn by :func:`fipwc_cli.frame.draw_frame`."""
    from PIL import Image

    from fipwc_cli.frame import draw_frame

    x = traj[["z", "zdot", "phi", "phidot", "theta", "thetadot"]].to_numpy()
    t = traj["t"].to_numpy()

    def caption(i: int) -> str:
        return (f"t = {t[i]:5.2f} s   z = {x[i, 0]:+.3f} m   phi = {np.degrees(x[i, 2]):+7.1f} deg   "
                f"theta = {np.degrees(x[i, 4]):+7.1f} deg   F = {traj['force'].iloc[i]:+6.2f} N")

    frames = [Image.fromarray(draw_frame(x[i], plant, caption=caption(i))) for i in range(0, len(x), max(1, stride))]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.gif")
    frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(1000 * dt * stride), loop=0)
    tmp.replace(path)
    return path


def _reward_axis(ax, values) -> None:
    """A linear reward axis when the values span less than two decades, else symlog with readable ticks."""
    v = np.abs(np.asarray([x for x in values if np.isfinite(x)], dtype=float))
    if len(v) and v.max() <= 100 * max(v.min(), 1e-9):
        return
    _symlog_y(ax, linthresh=10, subs=(1.0,))  # one labelled tick per decade


def _symlog_y(ax, linthresh: float, subs: tuple[float, ...]) -> None:
    """A symlog y axis whose ticks are written out (−1,000, not −10³) at ``subs`` of each decade, minor ticks
    unlabelled: a panel spanning one decade still gets readable values."""
    from matplotlib.ticker import FuncFormatter, NullFormatter, SymmetricalLogLocator

    ax.set_yscale("symlog", linthresh=linthresh)
    ax.yaxis.set_major_locator(SymmetricalLogLocator(base=10, linthresh=linthresh, subs=list(subs)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}".replace("-", "−")))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _session_times(m: pd.DataFrame) -> pd.DataFrame:
    """Episode end times made increasing over a resumed run's sessions: each session's clock restarts at
    0 in the appended monitor log, so a later session's times are offset by the earlier sessions' last."""
    t = m["t"].to_numpy(dtype=float)
    off = np.zeros_like(t)
    for i in np.flatnonzero(np.diff(t) < 0) + 1:
        off[i:] += t[i - 1]
    return m.assign(t=t + off)


def _validation_title(run_dir: Path) -> str:
    """'validation: N runs of seed S per scenario', read from the run's resolved config.yaml."""
    import yaml

    try:
        train = (yaml.safe_load((run_dir / "config.yaml").read_text()) or {}).get("train") or {}
        return f"validation: {int(train['eval_runs'])} runs of seed {int(train['eval_seed'])} per scenario"
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return "validation runs"


def _zoom_on_policy(ax, e: pd.DataFrame, baselines: dict) -> None:
    """An inset of the policy's validation mean against its residual base law's (the last of ``baselines``, the
    run's eval_baselines.json) when both lie within a twentieth of the panel's span: a residual on a good law moves
    by a few per run, which the zero-force and PD lines would otherwise flatten into one line."""
    named = list(baselines.items())
    if len(named) < 3 or not len(e):  # zero force and PD only: no residual base law
        return
    base_name, base = named[-1]
    ys = [*e["mean"], base["mean"]]
    lo, hi = ax.get_ylim()
    if (max(ys) - min(ys)) > (hi - lo) / 20:
        return
    pad = max(0.15 * (max(ys) - min(ys)), 1e-3 * max(abs(y) for y in ys), 1e-6)  # a margin at any scale
    z = ax.inset_axes([0.52, 0.38, 0.45, 0.42])
    z.plot(e["timesteps"], e["mean"], "-o", ms=3, color="tab:blue")
    z.axhline(base["mean"], color="tab:green", ls="--", lw=1)
    best = e["mean"].idxmax()
    z.plot(e["timesteps"][best], e["mean"][best], "*", ms=10, color="tab:red")
    z.set_ylim(min(ys) - pad, max(ys) + pad)
    z.set_title(f"zoom: policy mean against {base_name} mean", fontsize=7)
    z.tick_params(labelsize=6)
    z.grid(alpha=0.3)


def learning_curve(run_dir: Path, path: Path, x_label: str = "training transitions (agent decisions, all envs)",
                   shipped: bool = False) -> Path:
    """Left: validation reward (batch MC on fixed seeds, paper reward) with the baselines on the same runs.
    Right: the training signal (episodes of SB3 learners, or each ES generation's fitness)."""
    import glob
    import json

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(PAPER_SIZE[0] * 1.8, PAPER_SIZE[1] * 1.1))
    ev = run_dir / "evaluations.csv"
    seen = []
    if ev.exists():
        e = pd.read_csv(ev)
        a1.plot(e["timesteps"], e["mean"], "-o", ms=3, color="tab:blue", label="policy mean")
        a1.plot(e["timesteps"], e["median"], "-s", ms=3, color="tab:orange", label="policy median")
        seen += [*e["mean"], *e["median"]]
        best = e["mean"].idxmax()
        a1.plot(e["timesteps"][best], e["mean"][best], "*", ms=12, color="tab:red",
                label="best (shipped)" if shipped else "best (best_model.zip)")
        bl = run_dir / "eval_baselines.json"
        baselines = json.loads(bl.read_text()) if bl.exists() else {}
        if baselines:
            greys = ("0.15", "0.45", "tab:green", "tab:purple")
            for (name, v), col in zip(baselines.items(), greys, strict=False):
                a1.axhline(v["mean"], color=col, ls="--", lw=1, label=f"{name} mean")
                a1.axhline(v["median"], color=col, ls=":", lw=1, label=f"{name} median")
                seen += [v["mean"], v["median"]]
        _reward_axis(a1, seen)
        _zoom_on_policy(a1, e, baselines)
        a1.legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(0.0, -0.2), borderaxespad=0.5)
        if "generation" in x_label.lower():
            from matplotlib.ticker import MaxNLocator

            a1.xaxis.set_major_locator(MaxNLocator(integer=True))  # generations are whole numbers
    a1.set(xlabel=x_label, ylabel="episode reward (paper's), validation runs", title=_validation_title(run_dir))
    es_log = run_dir / "es_log.csv"
    if es_log.exists():
        g = pd.read_csv(es_log)
        a2.plot(g["generation"], g["fit_mean"], lw=1, label="mean over candidates")
        a2.plot(g["generation"], g["fit_best"], lw=1, label="best candidate")
        _reward_axis(a2, [*g["fit_mean"], *g["fit_best"]])
        a2.legend(fontsize=8)
        from matplotlib.ticker import MaxNLocator

        a2.xaxis.set_major_locator(MaxNLocator(integer=True))
        a2.set(xlabel="ES generations", ylabel="fitness (mean paper reward, new runs each generation)",
               title="search: each generation's candidates")
    else:
        frames = [_session_times(pd.read_csv(f, skiprows=1))
                  for f in sorted(glob.glob(str(run_dir / "monitor-*.csv")))]
        frames = [f for f in frames if len(f)]
        if frames:
            m = pd.concat(frames).sort_values("t", kind="stable")
            steps = m["l"].cumsum()
            a2.plot(steps, m["r"], lw=0.4, alpha=0.4, label="episode")
            a2.plot(steps, m["r"].rolling(64, min_periods=1).mean(), lw=1.5, label="rolling mean (64 episodes)")
            _reward_axis(a2, m["r"])
            a2.legend(fontsize=8)
        else:  # a short run finishes no training episode: say so rather than leave an empty panel
            a2.text(0.5, 0.5, "no training episode finished yet\n(an episode is 1000 steps of every env)",
                    ha="center", va="center", transform=a2.transAxes, fontsize=9, color="0.3")
        a2.set(xlabel="training decisions (all envs)", ylabel="episode reward (paper's, with exploration)",
               title="training episodes")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)  # bbox_inches="tight": the legend below and the right axis labels are kept whole


SCENARIO_TITLES = {"paper": "with d_ż (the paper's scenario)", "no_zdot": "without d_ż", "none": "no disturbance"}
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "v", "D", "P", "X", "*")


def _styles(controllers: list[str], learned: set[str]) -> dict[str, dict]:
    """One style per controller, the same in every panel: its own colour, line style and marker, so curves that
    coincide (a residual on its base law) stay visible; learned policies are drawn thicker, on top."""
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {c: {"color": colors[j % len(colors)], "ls": LINESTYLES[j % len(LINESTYLES)],
                "marker": MARKERS[j % len(MARKERS)], "lw": 2.2 if c in learned else 1.4,
                "zorder": 3 if c in learned else 2}
            for j, c in enumerate(controllers)}


def _scenario_title(s: str) -> str:
    base, _, extra = s.partition("+")
    return SCENARIO_TITLES.get(base, base) + (f" [{extra}]" if extra else "")


def reward_ecdf(results: pd.DataFrame, path: Path, names: dict[str, str] | None = None,
                learned: set[str] | None = None) -> Path:
    """Empirical CDF of the episode reward per controller, one panel per scenario, on a symlog axis.
    ``names`` maps labels to the names the tables use; ``learned`` lists the learned policies' labels."""
    names, learned = names or {}, learned or set()
    scen = list(dict.fromkeys(results["scenario"]))
    ctrls = sorted(results["controller"].unique())
    st = _styles(ctrls, learned)
    fig, axes = plt.subplots(1, len(scen), figsize=(PAPER_SIZE[0] * 0.85 * len(scen), PAPER_SIZE[1] * 1.25),
                             squeeze=False, sharey=True)
    for ax, s in zip(axes[0], scen, strict=True):
        g = results[results["scenario"] == s]
        for c, gc in g.groupby("controller", sort=True):
            r = np.sort(gc["reward"].to_numpy())
            y = np.arange(1, len(r) + 1) / len(r)
            sty = st[c]
            ax.step(r, y, where="post", color=sty["color"], ls=sty["ls"], lw=sty["lw"], zorder=sty["zorder"],
                    label=f"{names.get(c, c)} ({int(gc['diverged'].sum())} diverged)")
            # Markers at quantiles staggered per controller: curves that coincide still show each marker.
            j = ctrls.index(c)
            q = (np.arange(1, 8) + j / len(ctrls)) / 8.5
            marks = np.clip((q * (len(r) - 1)).astype(int), 0, len(r) - 1)
            ax.plot(r[marks], y[marks], ls="none", marker=sty["marker"], ms=4, color=sty["color"],
                    zorder=sty["zorder"])
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set(xlabel="episode reward (symlog; higher is better)", title=_scenario_title(s))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("share of runs with reward ≤ x")
    handles, labels = axes[0][0].get_legend_handles_labels()
    # The legend sits below the panels, off the data; markers are added to the handles.
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=st[c]["color"], ls=st[c]["ls"], lw=st[c]["lw"], marker=st[c]["marker"], ms=4)
               for c, _ in results.groupby("controller", sort=True) if c in set(results[results["scenario"] == scen[0]]
                                                                               ["controller"])]
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7,
               title="controller (runs that diverged, first panel)", title_fontsize=7, bbox_to_anchor=(0.5, -0.02))
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    return _save(fig, path)


def reward_vs_stiffness(results: pd.DataFrame, path: Path, names: dict[str, str] | None = None,
                        learned: set[str] | None = None, bins: int = 16) -> Path:
    """Median reward against the sampled k1 and k2 (N/m) per controller, in bins of equal counts, one row per
    scenario: which draws are hard (weak springs: the open-loop-unstable draws). Medians of binned runs, not a
    cloud of points, so six controllers stay readable in one panel."""
    names, learned = names or {}, learned or set()
    scen = list(dict.fromkeys(results["scenario"]))
    ctrls = sorted(results["controller"].unique())
    st = _styles(ctrls, learned)
    fig, axes = plt.subplots(len(scen), 2, figsize=(PAPER_SIZE[0] * 1.6, PAPER_SIZE[1] * len(scen) + 0.8),
                             squeeze=False, sharey="row")
    for row, s in zip(axes, scen, strict=True):
        g = results[results["scenario"] == s]
        for ax, k in zip(row, ("k1", "k2"), strict=True):
            edges = np.unique(np.quantile(g[k], np.linspace(0, 1, bins + 1)))
            for c, gc in g.groupby("controller", sort=True):
                idx = np.clip(np.searchsorted(edges, gc[k].to_numpy(), side="right") - 1, 0, len(edges) - 2)
                centre = [np.median(gc[k].to_numpy()[idx == b]) for b in range(len(edges) - 1) if (idx == b).any()]
                med = [np.median(gc["reward"].to_numpy()[idx == b]) for b in range(len(edges) - 1) if (idx == b).any()]
                sty = st[c]
                ax.plot(centre, med, color=sty["color"], ls=sty["ls"], lw=sty["lw"], marker=sty["marker"], ms=4,
                        zorder=sty["zorder"], label=names.get(c, c))
            _symlog_y(ax, linthresh=1.0, subs=(1.0, 2.0, 5.0))  # the paper's panel spans one decade
            ax.set(xlabel=f"sampled {k} [N/m] (bins of equal run counts)", title=f"{_scenario_title(s)}: vs {k}")
            ax.grid(alpha=0.3)
        row[0].set_ylabel("median episode reward (symlog)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=7, bbox_to_anchor=(0.5, 0.0))
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)


UNITS = {"k1": "N/m", "k2": "N/m", "b1": "N·s/m", "b2": "N·s/m", "b3": "N·s/m"}


def parameter_estimates(est: pd.DataFrame, truth: dict[str, float], nominal: dict[str, float],
                        redesigns_s: list[float], title: str, path: Path) -> Path:
    """An online identifier's estimates ±2σ of each uncertain parameter against the run's truth and the nominal
    value, over time (log axis, so the first tenth of a second is visible); red lines: the LQR redesigns.
    ``est`` has columns ``t`` [s] and ``<name>``, ``<name>_std`` for each parameter (SI units)."""
    names = [n for n in UNITS if n in est.columns]
    t = est["t"].to_numpy()
    keep = t > 0
    fig, axes = plt.subplots(len(names), 1, figsize=(7.5, 2.0 * len(names)), sharex=True)
    for ax, nm in zip(np.atleast_1d(axes), names, strict=True):
        th, sd = est[nm].to_numpy(), est[f"{nm}_std"].to_numpy()
        ax.fill_between(t[keep], (th - 2 * sd)[keep], (th + 2 * sd)[keep], color="tab:blue", alpha=0.25,
                        label="±2σ")
        ax.plot(t[keep], th[keep], color="tab:blue", lw=1.5, label="estimate")
        ax.axhline(truth[nm], color="k", ls="--", lw=1.2, label=f"truth {truth[nm]:.4g}")
        ax.axhline(nominal[nm], color="tab:gray", ls=":", lw=1.0, label=f"nominal {nominal[nm]:.4g}")
        first = int(np.argmax(keep))
        lo = min(truth[nm], nominal[nm], float(th[first] - 2 * sd[first]))
        hi = max(truth[nm], nominal[nm], float(th[first] + 2 * sd[first]))
        pad = 0.08 * (hi - lo) or 0.1 * abs(hi) or 1.0
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"{nm} [{UNITS[nm]}]")
        ax.set_xscale("log")
        ax.legend(loc="upper right", fontsize=8, ncol=4, framealpha=0.9)
        ax.grid(alpha=0.3, which="both")
        for s in redesigns_s:
            ax.axvline(s, color="tab:red", lw=0.6, alpha=0.4)
    np.atleast_1d(axes)[-1].set_xlabel("time [s] (log scale; red lines: LQR redesigns)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
