"""What a study leaves: the best trial as a ready preset, the best trial and a top-5 table on the console,
``best.json`` and Optuna's plots in ``<tune.out_dir>/<tune.name>/``.

Presets go to ``<out_dir>/conf`` (``tune.preset_dir`` overrides it), never into the package: every command with
the same ``--out`` adds that folder to Hydra's search path, so ``controller=<preset>``
(``pd``, ``nonlinear``) or ``agent=<preset>`` (``es``, ``ddpg``: the tuned hyper-parameters with the
preset's own training length; ``controller=<preset>`` then selects the best trial's trained model) picks
the result up like a shipped preset.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.results.store import write_text
from fipwc_cli.tune import CONTROLLER_TARGETS
from fipwc_cli.tune.space import Param, apply

PLOTS = ("history", "importances", "slice", "intermediate")
BASELINE = "baseline"  # user attribute of the trial of the configured values (optuna_study.queue_baseline)


def is_baseline(trial, base: dict | None) -> bool:
    return bool(trial.user_attrs.get(BASELINE)) or (base is not None and dict(trial.params) == dict(base))


def ranked(study) -> list:
    """Complete trials, best first."""
    import optuna

    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    return sorted(done, key=lambda t: t.value, reverse=study.direction == optuna.study.StudyDirection.MAXIMIZE)


def _header(cfg: DictConfig, best, url: str) -> str:
    t = cfg.tune
    what = "mean reward over " + ", ".join(t.scenarios) if t.objective == "mean" else "paper-fit loss J"
    return (f"# Written by `fipwc tune {t.target}` (fipwc_cli/tune/) on "
            f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC: the best trial ({best.number}) of study "
            f"{t.name!r} in {url}.\n"
            f"# Objective: {what} = {best.value:.6g} on {t.runs} runs of tuning seed {t.seed} "
            f"(disjoint from evaluation seed 0); search space conf/tune/{t.target}.yaml.\n"
            f"# Scenario: {_scenario_text(cfg)}. Rerunning the tune overwrites this file.\n")


def _scenario_text(cfg: DictConfig) -> str:
    from fipwc_cli.config import scenario_name

    lim = "none" if cfg.sim.F_max is None else f"{cfg.sim.F_max:g} N"
    return f"disturbance {scenario_name(cfg)}, F_max {lim}, dt {cfg.sim.dt:g} s, {cfg.sim.duration:g} s episodes"


def write_presets(cfg: DictConfig, best, params: list[Param], url: str) -> list[Path]:
    """Write the best trial as preset(s) ``tune.preset`` (module docstring); returns the files."""
    from fipwc_cli.tune.check import preset_root

    t = cfg.tune
    root = preset_root(cfg)
    values = {p.key: best.params[p.name] for p in params}
    tuned = apply(cfg, values)
    head = _header(cfg, best, url)
    out = []
    if t.target in CONTROLLER_TARGETS:
        ctrl = OmegaConf.to_container(tuned.controller, resolve=True)
        ctrl["label"] = str(t.preset)
        ctrl = {"defaults": [f"{ctrl['name']}_schema", "_self_"], "name": ctrl.pop("name"), "label": ctrl.pop("label"),
                **ctrl}
        out.append(_write(root / "controller" / f"{t.preset}.yaml", head, ctrl))
        return out
    agent = OmegaConf.to_container(tuned.agent, resolve=True)
    original = _agent_preset(root, cfg)
    for key in t.budget:  # the tuning budget is not part of the result: the preset keeps its own length
        leaf = str(key).removeprefix("agent.")
        v = OmegaConf.select(original, leaf, default=None) if original is not None else None
        if v is not None:
            OmegaConf.update(c := OmegaConf.create(agent), leaf, v, force_add=True)
            agent = OmegaConf.to_container(c)
    agent["name"] = str(t.preset)
    out.append(_write(root / "agent" / f"{t.preset}.yaml", head + f"# Retrain: fipwc train agent={t.preset}\n",
                      agent))
    model = Path(best.user_attrs.get("run_dir", "")) / "best_model.zip"
    if model.is_file():
        ctrl = {"defaults": ["policy_schema", "_self_"], "name": "policy", "label": str(t.preset),
                "path": str(model.resolve()), "device": "cpu"}
        out.append(_write(root / "controller" / f"{t.preset}.yaml",
                          head + "# The best trial's own model, trained with the tuning budget.\n", ctrl))
    return out


def _agent_preset(root: Path, cfg: DictConfig):
    from fipwc_cli.paths import conf_dir

    for d in (root, conf_dir()):
        p = d / "agent" / f"{cfg.agent.name}.yaml"
        if p.is_file():
            return OmegaConf.load(p)
    return None


def _write(path: Path, head: str, node: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, head + OmegaConf.to_yaml(OmegaConf.create(node)))
    return path


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:,.4g}"
    return str(v)


def print_best(cfg: DictConfig, study, params: list[Param], top: list) -> None:
    from rich.console import Console
    from rich.table import Table

    best = top[0]
    con = Console(width=max(Console().width, 40 + 11 * (len(params) + 2)))
    con.print(f"Best trial {best.number}: value {best.value:,.6g}; " +
              ", ".join(f"{p.name}={_fmt(best.params[p.name])}" for p in params))
    attrs = [k for k in best.user_attrs if k.startswith("mean_")]  # the objective's parts, per scenario
    tab = Table(title=f"Top {min(5, len(top))} of {len(top)} complete trials ({len(study.trials)} in the study)")
    for col in ("rank", "trial", "value", *[p.name for p in params], *[a.replace("_", " ", 1) for a in attrs]):
        tab.add_column(col, justify="right", overflow="fold")
    for i, tr in enumerate(top[:5], 1):
        tab.add_row(str(i), str(tr.number), _fmt(float(tr.value)), *[_fmt(tr.params.get(p.name)) for p in params],
                    *[_fmt(tr.user_attrs.get(k)) for k in attrs])
    con.print(tab)


def save_plots(study, study_dir: Path) -> dict[str, str]:
    """Optuna's optimisation history, parameter importances, slice plot (and, with reports, intermediate
    values) as PNGs; returns name → file, or name → why it was skipped."""
    import logging
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    logging.getLogger("matplotlib.category").setLevel(logging.WARNING)  # categorical axes (batch_size) are meant
    import matplotlib.pyplot as plt
    import optuna
    from optuna.visualization import matplotlib as vm

    fns = {"history": vm.plot_optimization_history, "importances": vm.plot_param_importances,
           "slice": vm.plot_slice, "intermediate": vm.plot_intermediate_values}
    has_reports = any(t.intermediate_values for t in study.trials)
    out = {}
    for name in PLOTS:
        if name == "intermediate" and not has_reports:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                warnings.simplefilter("ignore", UserWarning)  # tight_layout on Optuna's colour-bar axes
                ax = fns[name](study)
                first = ax.flat[0] if hasattr(ax, "flat") else ax
                fig = first.figure
                if name == "slice":  # one panel per parameter, and the trial colour bar at the right
                    fig.set_size_inches(max(8.0, 3.2 * len(getattr(ax, "flat", [ax])) + 1.5), 4.0)
                else:
                    fig.tight_layout()
            path = study_dir / f"{name}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            out[name] = str(path)
        except (ValueError, RuntimeError, ZeroDivisionError) as e:  # e.g. importances need 2+ complete trials
            out[name] = f"skipped: {e}"
    return out


def report(cfg: DictConfig, study, params: list[Param], study_dir: Path, url: str) -> dict:
    """Print the best trial and the top 5, write the presets, best.json and the plots."""
    top = ranked(study)
    if not top:
        print(f"No complete trial in study {cfg.tune.name!r} yet (all {len(study.trials)} pruned or failed); "
              f"no preset written")
        return {}
    print_best(cfg, study, params, top)
    best = top[0]
    hold = baseline_check(cfg, study, params, best)
    presets = [] if hold else write_presets(cfg, best, params, url)
    plots = save_plots(study, study_dir)
    info = {"study": str(cfg.tune.name), "storage": url, "target": str(cfg.tune.target),
            "direction": study.direction.name.lower(), "trials": len(study.trials),
            "states": _states(study), "best": {"number": best.number, "value": best.value, "params": best.params,
                                               "user_attrs": best.user_attrs},
            "presets": [str(p) for p in presets], "preset_withheld": hold, "plots": plots}
    write_text(study_dir / "best.json", json.dumps(info, indent=2, default=str) + "\n")
    for p in presets:
        group, name = p.parent.name, p.stem
        out = str(cfg.get("out_dir") or "outputs")
        where = "" if out == "outputs" else f" and --out {out}"
        print(f"Preset written to {p}: select it with {group}={name}{where}")
    print(f"Plots and best.json in {study_dir}")
    return info


def baseline_check(cfg: DictConfig, study, params: list[Param], best) -> str | None:
    """Why no preset may be written yet (None: write it), printing what the comparison with the baseline is."""
    import optuna

    from fipwc_cli.tune.space import current

    t = cfg.tune
    base = current(cfg, params) if t.enqueue_current and t.sampler != "nelder_mead" else None
    if base is None:
        print("Note: the study has no baseline trial of the configured values (tune.enqueue_current=false, "
              "tune.sampler=nelder_mead, or nothing configured): the preset is not compared with them", flush=True)
        return None
    trials = [tr for tr in study.trials if is_baseline(tr, base)]
    done = [tr for tr in trials if tr.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        states = ", ".join(tr.state.name.lower() for tr in trials) or "not run"
        why = f"the baseline trial (the configured values) is not complete ({states})"
        print(f"No preset written: {why}; a preset is written only once it can be compared with the baseline: "
              f"rerun `fipwc tune {t.target}` (the baseline is re-queued first)", flush=True)
        return why
    ref = done[0]
    if is_baseline(best, base):
        print(f"The best trial is the baseline (trial {ref.number}, the configured values, {ref.value:,.6g}): no "
              f"trial beat them; the preset repeats them", flush=True)
    else:
        print(f"The best trial {best.number} ({best.value:,.6g}) beats the baseline, trial {ref.number} "
              f"({ref.value:,.6g})", flush=True)
    return None


def _states(study) -> dict[str, int]:
    out: dict[str, int] = {}
    for t in study.trials:
        out[t.state.name.lower()] = out.get(t.state.name.lower(), 0) + 1
    return out
