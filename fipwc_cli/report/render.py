"""Render a comparison report from Parquet studies only (never simulates).

Outputs in the report folder: ``table1.{md,csv,tex}``, ``paired.{md,csv}``,
``figures/*.png`` and ``README.md`` linking them. Numbers are rounded only in
the Markdown and LaTeX; the CSV files carry full precision.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from urllib.parse import quote

import pandas as pd

from fipwc_cli.config import LABEL_KEYS
from fipwc_cli.report import tables
from fipwc_cli.results import store
from fipwc_cli.results.catalog import load_identities, studies_in

PAPER_FIGURES = {  # (controller kind, base scenario) -> the paper's figure numbers (angles, force, motion)
    ("pd", "no_zdot"): ("5", "6", "7"),
    ("drl", "paper"): ("8", "9", "10"),
    ("pd", "paper"): (None, None, "11"),
}


def check_mixing(idents: dict[str, dict], allow_mixed: bool) -> None:
    """Refuse studies whose configs differ in anything but controller and scenario (unless allowed)."""
    def core(i: dict) -> dict:
        return {k: v for k, v in i.items() if k not in ("controller", *LABEL_KEYS)} | {
            "plant": {k: v for k, v in (i.get("plant") or {}).items() if k != "tip_phi_gravity"}}

    items = list(idents.items())
    if not items or allow_mixed:
        return
    ref_id, ref = items[0][0], core(items[0][1])
    for sid, ident in items[1:]:
        c = core(ident)
        if c != ref:
            keys = sorted(k for k in set(c) | set(ref) if c.get(k) != ref.get(k))
            raise store.StudyError(f"studies {ref_id} and {sid} differ in {keys}; compare only studies with "
                                   f"the same seed, runs, plant and sim, or pass compare.allow_mixed=true")


def load_results(src: Path, allow_mixed: bool) -> tuple[pd.DataFrame, dict[str, Path]]:
    studies = studies_in(src)
    if not studies:
        raise store.StudyError(f"no studies (results.parquet) under {src}; run `fipwc compare` or `fipwc mc` first")
    frames = [store.read_results(d) for d in studies.values()]
    idents = load_identities(studies)
    check_mixing(idents, allow_mixed)
    for (sid, _), f in zip(studies.items(), frames, strict=True):
        # The controller kind from the study's stored identity: the report never guesses it from a label.
        f["law"] = str(((idents.get(sid) or {}).get("controller") or {}).get("name") or "policy")
    df = pd.concat(frames, ignore_index=True)
    dup = df.groupby(["controller", "scenario"])["study"].nunique()
    if (dup > 1).any():
        (c, s) = dup[dup > 1].index[0]
        raise store.StudyError(f"two different studies are both {c}/{s}; keep one of them in the folder")
    return df, studies


def render(src: Path, out: Path, allow_mixed: bool = False, figures: bool = True, resamples: int = 2000) -> None:
    df, studies = load_results(src, allow_mixed)
    full = df
    if (src / "seeds.json").is_file():  # each training seed is summarised in seeds.md, not as a row of Table 1
        seed_labels = {r["label"] for runs in json.loads((src / "seeds.json").read_text()).values() for r in runs}
        df = df[~df["controller"].isin(seed_labels)]
    if src.resolve() != out.resolve():
        for sid, d in studies.items():
            dest = out / "studies" / sid
            dest.mkdir(parents=True, exist_ok=True)
            for f in store.STUDY_FILES:
                if (d / f).exists():
                    shutil.copyfile(d / f, dest / f)
        if (src / "trajectories").is_dir():
            shutil.copytree(src / "trajectories", out / "trajectories", dirs_exist_ok=True)
    t1 = tables.table1(df, resamples)
    pr = tables.paired(df, resamples)
    shown = tables.table1_display(t1)
    store.write_text(out / "table1.md", tables.markdown(shown))
    store.atomic_write(out / "table1.csv", lambda p: t1.to_csv(p, index=False))
    store.write_text(out / "table1.tex", tables.latex(t1))
    store.write_text(out / "paired.md", tables.markdown(tables.paired_display(pr)) if len(pr) else "none\n")
    store.atomic_write(out / "paired.csv", lambda p: pr.to_csv(p, index=False))
    figs = render_figures(df, out, out / "trajectories") if figures else []
    if (src / "seeds.json").is_file():
        figs += render_seeds(full, src, out, resamples, figures)
    limits = {(i.get("sim") or {}).get("F_max") for i in load_identities(studies).values()}
    store.write_text(out / "README.md", readme(df, shown, pr, figs, studies, limits))
    _print(shown)


def render_figures(df: pd.DataFrame, out: Path, tdir: Path) -> list[tuple[str, str]]:
    from fipwc_cli.model.params import PlantParams
    from fipwc_cli.report import figures as F

    fdir = out / "figures"
    made: list[tuple[str, str]] = []
    laws = tables.laws(df)  # label -> controller kind, from the studies' identities
    names = {c: tables.controller_name(c, laws[c]) for c in laws}  # the tables' names, not internal labels
    learned = {c for c in laws if tables.kind(laws[c]) == "drl"}
    made.append(("Reward distributions (ECDF, symlog axis)",
                 F.reward_ecdf(df, fdir / "reward_ecdf.png", names, learned).relative_to(out).as_posix()))
    made.append(("Reward against the sampled k1 and k2",
                 F.reward_vs_stiffness(df, fdir / "reward_vs_k.png", names, learned).relative_to(out).as_posix()))
    metas = sorted(tdir.glob("*.json")) if tdir.is_dir() else []
    ou_done = False
    for mf in metas:
        meta = json.loads(mf.read_text())
        traj = pd.read_parquet(mf.with_suffix(".parquet"))
        plant = PlantParams(**meta["plant"])
        law = laws.get(meta["controller"], "policy")
        key = (tables.kind(law), tables.base_scenario(meta["scenario"]))
        nums = PAPER_FIGURES.get(key, (None, None, None))
        who = f"{tables.row_label(meta['controller'], meta['scenario'], law)}: run {meta['run']} " \
              f"(reward {meta['reward']:,.2f}, study mean {meta['study_mean']:,.2f})"
        stem = _slug(f"{meta['controller']}-{meta['scenario']}")
        for what, fn, num in (("angles", F.angles, nums[0]), ("force", F.force, nums[1]),
                              ("motion", F.motion, nums[2])):
            p = fdir / f"{stem}-{what}.png"
            if what == "angles":
                fn(traj, who, p)
            elif what == "force":
                fn(traj, who, p, F_max=meta["F_max"])
            else:
                fn(traj, plant, who, p)
            note = F.fall_note(traj)
            title = (f"{what.capitalize()}, {who}" + (f" — the paper's Fig. {num}" if num else "")
                     + (f"; {note}" if note and what != "force" else ""))
            made.append((title, p.relative_to(out).as_posix()))
        if not ou_done and tables.base_scenario(meta["scenario"]) == "paper":
            p = F.disturbances(traj, f"OU disturbance histories (seed {meta['seed']}, run {meta['run']})",
                               fdir / "ou_disturbances.png")
            made.insert(0, ("Sample OU disturbance histories — the paper's Figs. 3-4",
                            p.relative_to(out).as_posix()))
            ou_done = True
    for mf in sorted((tdir / "estimates").glob("*.json")) if (tdir / "estimates").is_dir() else []:
        meta = json.loads(mf.read_text())
        est = pd.read_parquet(mf.with_suffix(".parquet"))
        law = laws.get(meta["controller"], "adaptive")
        who = f"{tables.row_label(meta['controller'], meta['scenario'], law)}: run {meta['run']}"
        p = F.parameter_estimates(est, meta["truth"], meta["nominal"], meta["redesigns_s"],
                                  f"Parameter estimates, {who} (open-loop unstable; reward {meta['reward']:,.2f})",
                                  fdir / f"{_slug(meta['controller'] + '-' + meta['scenario'])}-estimates.png")
        made.append((f"Online parameter estimates converging, {who} (a representative open-loop-unstable run)",
                     p.relative_to(out).as_posix()))
    return made


def _slug(name: str) -> str:
    """A file name for a label: letters, digits, ``-``, ``_``, ``.`` and ``+`` kept, anything else ``_`` (a label
    such as "MPC (true plant, oracle)" makes no spaces or brackets in links)."""
    import re

    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("_")


def render_seeds(df: pd.DataFrame, src: Path, out: Path, resamples: int, figures: bool) -> list[tuple[str, str]]:
    """``seeds.{md,csv}`` and the performance profile of the learned methods' training seeds (``seeds.json``)."""
    from fipwc_cli.report import seeds as S

    methods = json.loads((src / "seeds.json").read_text())
    if src.resolve() != out.resolve():
        shutil.copyfile(src / "seeds.json", out / "seeds.json")
    t = S.aggregate(df, methods, max(resamples, 100))
    store.write_text(out / "seeds.md", S.markdown(t))
    store.atomic_write(out / "seeds.csv", lambda p: t.to_csv(p, index=False))
    made = [("Learned methods over their training seeds (the table)", "seeds.md")]
    if figures:
        law = tables.laws(df)
        names = {c: tables.controller_name(c, law[c]) for c in law}
        p = S.performance_profile(df, methods, out / "figures" / "performance_profile.png", names)
        made.append(("Performance profiles over training seeds (share of episodes below each cost)",
                     p.relative_to(out).as_posix()))
    return made


def _limit_text(limits: set) -> str:
    """The actuator limit(s) of the studies: ``F_max = 20 N``, or none (``sim.F_max=null``)."""
    shown = sorted(("none (sim.F_max=null)" if v is None else f"{float(v):g} N") for v in limits)
    return f"Actuator limit F_max: {', '.join(shown)}." if shown else ""


def readme(df, shown, pr, figs, studies, limits: set | None = None) -> str:
    runs = sorted(df.groupby("study")["run"].count().unique())
    seeds = sorted(df["seed"].unique())
    lines = ["# fipwc comparison report", "",
             f"{len(studies)} studies, {', '.join(map(str, runs))} runs each, seed {', '.join(map(str, seeds))}. "
             "Rewards are the paper's (eq. 12, divergence scored −1e7). Every study meets the same plants and "
             "disturbances run for run, so the paired differences below compare like with like. "
             + _limit_text(limits or set()), "",
             "## Table 1", "", tables.markdown(shown),
             "Files: [table1.md](table1.md), [table1.csv](table1.csv) (full precision), "
             "[table1.tex](table1.tex).", "",
             "## Paired comparisons", "",
             "mean(A−B) is the mean over runs of reward_A − reward_B, with its 95% bootstrap CI. A is the challenger "
             "and B its baseline (a learned policy against a classical law, else a later row of Table 1 against an "
             "earlier one), so a positive mean(A−B) means A is better.", "",
             tables.markdown(tables.paired_display(pr)) if len(pr) else "none", "",
             "## Figures", "",
             "The angle, force and motion figures of each study show its representative run: the run whose "
             "reward is closest to the study's mean, as the paper chose its figures. Where that pendulum falls "
             "over (|φ| or |θ| beyond 90°), the caption and the figure say so.", ""]
    lines += [f"- [{t}]({p})" for t, p in figs] or ["(none)"]
    lines += ["", "## Studies", ""]
    lines += [study_links(sid) for sid in sorted(studies)]
    lines += ["", "Rebuild this report without simulating: `fipwc compare --from <this folder>`.", ""]
    return "\n".join(lines)


def study_links(sid: str) -> str:
    """The README's line for study ``sid``. A study id holds its label ("MPC (true plant, oracle)-paper-…"), whose
    spaces and parentheses would end a Markdown link target, so the targets are percent-encoded."""
    q = quote(sid)
    return f"- `{sid}`: [summary](studies/{q}/{store.SUMMARY_MD}), [results](studies/{q}/{store.RESULTS})"


def _print(shown: pd.DataFrame) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    t = Table(title="Table 1 (ours beside the paper's)")
    for c in shown.columns:
        t.add_column(c, justify="left" if c == "Control System" else "right")
    for r in shown.itertuples(index=False):
        t.add_row(*(escape(str(v)) for v in r))  # labels like "PD [stationary_std]" are not markup
    Console(width=max(Console().width, 180)).print(t)
