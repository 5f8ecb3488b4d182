"""Table 1 and the paired comparisons, computed from results tables only.

Rows follow the paper's order (PD no d_ż, DRL no d_ż, PD, DRL), then any extra
rows. Whether a row is classical or learned comes from its study's stored identity (the controller kind,
``controller.name``, looked up in :mod:`fipwc_cli.controllers.registry`), never from its label: the paper's
PD numbers appear beside every PD law, its DRL numbers beside every learned policy. The shipped ``best``
policy (found by an evolution strategy, not by DRL: a residual on the nonlinear law) is labelled "Best learned (ES on
nonlinear)".
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd

from fipwc_cli.results.summary import bootstrap_mean_ci, reward_stats, stability_split

PAPER_TABLE1 = {  # (kind, scenario) -> (average, standard deviation), the paper's Table 1
    ("pd", "no_zdot"): (-111.72, 183.52),
    ("drl", "no_zdot"): (-63.83, 61.12),
    ("pd", "paper"): (-79005.72, 132957.99),
    ("drl", "paper"): (-212.35, 105.79),
}
PAPER_ORDER = [("pd", "no_zdot"), ("drl", "no_zdot"), ("pd", "paper"), ("drl", "paper")]
SCENARIO_TEXT = {"paper": "", "no_zdot": " no d_ż", "none": " no disturbance"}
NAMES = {"pd_paper_fit": "PD (fitted to the paper)", "pd_textbook": "PD (textbook)",
         "best": "Best learned (ES on nonlinear)", "memory": "Learned with memory (ES on adaptive)",
         "ce_student": "Learned (CE planner distilled by DAgger)"}
"""Labels of shipped presets whose row names say more than their law's title."""


def law_kind(law: str) -> tuple[bool, str]:
    """``(learned, title)`` of the controller kind ``law`` (a study's ``controller.name``), from the registry."""
    from fipwc_cli.controllers.registry import CONTROLLERS

    k = CONTROLLERS.get(law)
    return (k.learned, k.title) if k is not None else (True, law)


def _law_position(law: str) -> int:
    """A classical law's place among the rows: the registry's order (zero, PD, LQR, nonlinear, adaptive, MPC, ...);
    a law the registry does not know comes last."""
    from fipwc_cli.controllers.registry import CONTROLLERS

    names = [n for n, k in CONTROLLERS.items() if not k.learned]
    return names.index(law) if law in names else len(names)


def kind(law: str) -> str:
    """The paper's row kind of controller kind ``law``: ``pd``, ``drl`` (any learned policy), or the law."""
    learned, _ = law_kind(law)
    return "drl" if learned else law


def base_scenario(scenario: str) -> str:
    return scenario.split("+", 1)[0]


def controller_name(controller: str, law: str) -> str:
    """A controller's name in tables and figures: the law's title, with the label when it is not the law's own
    (``PD (stiff_pd)``); ``PD (tuned)`` for a ``fipwc tune`` preset; ``DRL (label)`` for a learned policy."""
    learned, title = law_kind(law)
    if controller in NAMES:
        return NAMES[controller]
    if learned:
        return f"DRL ({controller})"
    if controller == law:
        return title
    if controller == f"{law}_tuned":
        return f"{title} (tuned)"
    if controller.lower().startswith(title.lower()):  # a label that names the law already ("MPC (true plant, ...)")
        return controller
    return f"{title} ({controller})"


def row_label(controller: str, scenario: str, law: str) -> str:
    """The row's name: :func:`controller_name` and the scenario (``PD no d_ż``, ``PD [unbounded]``)."""
    name = controller_name(controller, law)
    extra = scenario.split("+", 1)[1] if "+" in scenario else ""
    return name + SCENARIO_TEXT.get(base_scenario(scenario), f" {base_scenario(scenario)}") + \
        (f" [{extra}]" if extra else "")


def _order_key(controller: str, scenario: str, law: str) -> tuple:
    k = (kind(law), base_scenario(scenario))
    paper_pos = PAPER_ORDER.index(k) if k in PAPER_ORDER else len(PAPER_ORDER)
    learned, _ = law_kind(law)
    pos = -1 if learned else _law_position(law)
    return (paper_pos, scenario, pos, controller)


def laws(results: pd.DataFrame) -> dict[str, str]:
    """Label → controller kind (``law``) of each study in ``results`` (the column ``law`` that
    :func:`fipwc_cli.report.render.load_results` adds from each study's stored identity)."""
    if "law" not in results.columns:
        raise ValueError("results need a 'law' column (the controller kind of each study's identity); "
                         "load studies with fipwc_cli.report.render.load_results")
    return dict(zip(results["controller"], results["law"], strict=True))


def table1(results: pd.DataFrame, resamples: int = 2000) -> pd.DataFrame:
    """One row per (controller, scenario) with our statistics and the paper's beside them."""
    rows = []
    law = laws(results)
    for (ctrl, scen), g in results.groupby(["controller", "scenario"], sort=False):
        s = reward_stats(g["reward"].to_numpy(), g["diverged"].to_numpy(), resamples)
        split = stability_split(g) if "open_loop_stable" in g.columns else {}
        paper = PAPER_TABLE1.get((kind(law[ctrl]), base_scenario(scen)), (np.nan, np.nan))
        rows.append({
            "Control System": row_label(ctrl, scen, law[ctrl]), "controller": ctrl, "scenario": scen,
            "Average": s["mean"], "Standard Deviation": s["std"],
            "Paper Average": paper[0], "Paper Standard Deviation": paper[1],
            "Median": s["median"], "P5": s["p05"], "P95": s["p95"], "Diverged": s["diverged"],
            "CI95 low": s["ci95_low"], "CI95 high": s["ci95_high"], "Runs": s["runs"],
            "Mean (stable draws)": split.get("stable", {}).get("mean", np.nan),
            "Mean (unstable draws)": split.get("unstable", {}).get("mean", np.nan),
            "Unstable draws": split.get("unstable", {}).get("runs", 0),
        })
    rows.sort(key=lambda r: _order_key(r["controller"], r["scenario"], law[r["controller"]]))
    return _with_bound_gaps(pd.DataFrame(rows), results, law)


BOUND = "clairvoyant"
"""The controller kind whose study is each scenario's bound (an oracle that knows the plant and the future)."""


def _with_bound_gaps(t: pd.DataFrame, results: pd.DataFrame, law: dict[str, str]) -> pd.DataFrame:
    """Where a scenario has a clairvoyant bound study: each row's paired gap to it on the runs both hold,
    ``mean(row − bound)`` (negative: below the bound), and the share of the bound's gain over the nonlinear law
    the row captures, ``(row − nonlinear) / (bound − nonlinear)`` on those runs. NaN without a bound."""
    gaps, shares = [], []
    for _, r in t.iterrows():
        g = results[results["scenario"] == r["scenario"]]
        wide = g.pivot(index="run", columns="controller", values="reward")
        bound = [c for c in wide.columns if law[c] == BOUND]
        base = [c for c in wide.columns if c == "nonlinear" or (law[c] == "nonlinear" and c == law[c])]
        if not bound:
            gaps.append(np.nan)
            shares.append(np.nan)
            continue
        both = wide[list(dict.fromkeys([r["controller"], bound[0], *base[:1]]))].dropna()
        gap = float((both[r["controller"]] - both[bound[0]]).mean())
        gaps.append(gap)
        if base:
            den = float((both[bound[0]] - both[base[0]]).mean())
            shares.append(float((both[r["controller"]] - both[base[0]]).mean()) / den if den else np.nan)
        else:
            shares.append(np.nan)
    if not np.isfinite(gaps).any():
        return t
    return t.assign(**{"Gap to bound": gaps, "Share of the bound's gain": shares})


def paired(results: pd.DataFrame, resamples: int = 2000) -> pd.DataFrame:
    """For each scenario and pair of controllers (A, B): mean of (reward_A − reward_B) over the same runs,
    its 95% bootstrap CI, and the share of runs where A scores higher than B. A is the challenger and B its
    baseline: a learned policy minus a classical law, or a later row of Table 1 minus an earlier one (PD
    first), so a positive difference always reads "A is better than B"."""
    rows = []
    law = laws(results)
    for scen, g in results.groupby("scenario", sort=False):
        wide = g.pivot(index="run", columns="controller", values="reward")
        # Each pair as (A, B) = (the challenger, its baseline): B is the classical law where one is learned,
        # else the one earlier in Table 1's order (PD first). mean(A−B) > 0 means A scores higher (better).
        ctrls = sorted(wide.columns, key=lambda c: (kind(law[c]) == "drl", _order_key(c, scen, law[c])))
        for b, a in combinations(ctrls, 2):
            both = wide[[a, b]].dropna()
            diff = (both[a] - both[b]).to_numpy()
            if len(diff) == 0:
                continue
            lo, hi = bootstrap_mean_ci(diff, resamples)
            rows.append({"scenario": scen, "A": a, "B": b, "runs": len(diff), "mean(A-B)": float(diff.mean()),
                         "CI95 low": lo, "CI95 high": hi, "share A>B": float((diff > 0).mean()),
                         "share A<B": float((diff < 0).mean())})
    return pd.DataFrame(rows)


def _fmt(v, digits: int = 2) -> str:
    if isinstance(v, float | np.floating):
        return "" if np.isnan(v) else f"{v:,.{digits}f}"
    return str(v)


TABLE1_SHOWN = ["Control System", "Average", "Standard Deviation", "Paper Average", "Paper Standard Deviation",
                "Median", "P5", "P95", "Diverged", "Mean (stable draws)", "Mean (unstable draws)", "95% CI of mean"]


def table1_display(t: pd.DataFrame) -> pd.DataFrame:
    """Formatted strings, as in the Markdown and terminal tables (with the bound's columns when it is there)."""
    out = pd.DataFrame({c: t[c].map(_fmt) for c in TABLE1_SHOWN[:-1]})
    out["95% CI of mean"] = [f"[{_fmt(a)}, {_fmt(b)}]" for a, b in zip(t["CI95 low"], t["CI95 high"], strict=True)]
    if "Gap to bound" in t.columns:
        out["Gap to bound (paired)"] = t["Gap to bound"].map(_fmt)
        out["Share of the bound's gain"] = t["Share of the bound's gain"].map(
            lambda v: "" if not np.isfinite(v) else f"{100 * v:.1f}%")
    return out


def markdown(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    rule = "|" + "|".join("---" if i == 0 else "---:" for i in range(len(cols))) + "|"
    lines = ["| " + " | ".join(cols) + " |", rule]
    lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def paired_display(p: pd.DataFrame) -> pd.DataFrame:
    if p.empty:
        return p
    return pd.DataFrame({
        "scenario": p["scenario"], "A": p["A"], "B": p["B"], "runs": p["runs"],
        "mean(A-B)": p["mean(A-B)"].map(_fmt),
        "95% CI": [f"[{_fmt(a)}, {_fmt(b)}]" for a, b in zip(p["CI95 low"], p["CI95 high"], strict=True)],
        "share A>B": p["share A>B"].map(lambda v: f"{v:.3f}"), "share A<B": p["share A<B"].map(lambda v: f"{v:.3f}"),
    })


def latex(t: pd.DataFrame) -> str:
    """A ``tabular`` close to the paper's Table 1, with our figures and theirs."""
    def esc(s: str) -> str:
        return s.replace("_", r"\_").replace(r"d\_ż", r"$d_{\dot{z}}$")

    lines = [r"\begin{tabular}{|c|c|c|c|c|}", r"\hline",
             r"\textbf{Control System} & \textbf{Average} & \textbf{Standard Deviation} & "
             r"\textbf{Paper Average} & \textbf{Paper Std.} \\", r"\hline"]
    for _, r in t.iterrows():
        cells = [esc(r["Control System"])] + [_fmt(r[c]) for c in
                                             ("Average", "Standard Deviation", "Paper Average",
                                              "Paper Standard Deviation")]
        lines += [" & ".join(cells) + r" \\", r"\hline"]
    lines.append(r"\end{tabular}")
    return "\n".join(lines) + "\n"
