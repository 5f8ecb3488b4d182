"""``fipwc compare``: run (or reuse) the studies of controllers × scenarios, then render the report.

Compute phase: for each (controller, scenario) compose the study's config, reuse
its folder if an identical study already finished (same identity hash), else run
it (resuming any finished chunks). Every study uses the same seed and runs, so
comparisons are paired. The report folder receives a copy of each study's
Parquet results and, for the run whose reward is closest to the study's mean
(as the paper chose its figures), that run's trajectory.

Render phase (:mod:`fipwc_cli.report.render`) reads only those Parquet files, so
``fipwc compare --from DIR`` rebuilds the same tables without simulating. This is command code: it
composes the services (study, episode, report); nothing under ``report/`` imports it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fipwc_cli.errors import ConfigError
from fipwc_cli.logs import info
from fipwc_cli.results import store


def _dropped(override: str) -> bool:
    """Overrides a comparison sets per study itself: the controller (group and keys), the disturbance
    group choice (``disturbance.x=...`` keys are kept: they apply to every scenario), compare.*, hydra.*."""
    key = override.lstrip("~+").split("=", 1)[0]
    return (key in ("controller", "disturbance", "mc.resume") or key.startswith(("controller.", "compare.", "hydra")))


def controller_overrides(entry: str) -> list[str]:
    """``pd`` → ``controller=pd``; ``td3@path/model.zip`` → a policy controller labelled td3."""
    if "@" in entry:
        label, path = entry.split("@", 1)
        if not label or not path:
            raise ConfigError(f"compare.controllers entry {entry!r} must be a preset name or LABEL@PATH")
        return ["controller=policy", f"controller.path='{path}'", f"controller.label={label}"]
    return [f"controller={entry}"]


def check_compare_config(cfg: DictConfig) -> None:
    c = cfg.compare
    if c.from_dir is not None:
        if not Path(c.from_dir).is_dir():
            raise ConfigError(f"compare --from folder {c.from_dir!r} does not exist; pass a report folder "
                              f"(outputs/compare/...) or a folder of studies")
        from fipwc_cli.report.render import load_results

        load_results(Path(c.from_dir), bool(c.allow_mixed))  # missing, corrupt or mixed studies fail here
        return
    if not c.controllers or not c.scenarios:
        raise ConfigError("compare.controllers and compare.scenarios must each name at least one entry")
    # Each study's own config is checked by fipwc_cli.validate (as `fipwc mc` would check it), before Hydra runs.


def seed_runs(cfg: DictConfig) -> dict[str, list[dict]]:
    """The training runs of each method in ``compare.seeds`` (method → comma list of run-folder globs, or
    ``shipped:NAME``): label ``<method>-<folder>``, the policy file (``best_model.zip``, selected on the
    validation seed, else ``model.zip``), its seed and training wall time (``train_info.json``)."""
    import glob
    import json

    out: dict[str, list[dict]] = {}
    for method, spec in (cfg.compare.get("seeds") or {}).items():
        runs = []
        for entry in [e.strip() for e in str(spec).split(",") if e.strip()]:
            if entry.startswith("shipped:"):
                from fipwc_cli.controllers.policy import resolve_path

                folders, shipped = [resolve_path(entry).parent], True
            else:
                folders, shipped = [Path(p) for p in sorted(glob.glob(entry)) if Path(p).is_dir()], False
            if not folders:
                raise ConfigError(f"compare.seeds.{method}: {entry!r} matches no run folder; pass training run "
                                  f"folders (e.g. outputs/models/{method}-seed*) or shipped:NAME")
            for d in folders:
                model = next((d / f for f in ("best_model.zip", "model.zip") if (d / f).is_file()), None)
                if model is None:
                    raise ConfigError(f"compare.seeds.{method}: {d} holds no best_model.zip or model.zip")
                info_f = d / "train_info.json"
                tinfo = json.loads(info_f.read_text()) if info_f.is_file() else {}
                # es + es-seed3 → es-seed3; a folder of another name keeps the method in front of it
                name = "shipped" if shipped else d.name
                label = name if name.startswith(f"{method}-") else f"{method}-{name}"
                runs.append({"label": label, "path": str(model.resolve()), "seed": tinfo.get("seed"),
                             "train_wall_s": tinfo.get("wall_seconds"), "shipped": shipped})
        labels = [r["label"] for r in runs]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"compare.seeds.{method} lists a run folder twice: {labels}")
        out[str(method)] = runs
    return out


def study_overrides(cfg: DictConfig, base: list[str]) -> list[list[str]]:
    kept = [o for o in base if not _dropped(o)]
    entries = [str(c) for c in cfg.compare.controllers]
    entries += [f"{r['label']}@{r['path']}" for runs in seed_runs(cfg).values() for r in runs]
    return [[*kept, *controller_overrides(e), f"disturbance={scen}", "mc.resume=true"]
            for scen in cfg.compare.scenarios for e in entries]


def _compose(ovs: list[str]) -> DictConfig:
    """Compose inside a running Hydra app (its config loader) or standalone."""
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        from hydra import compose

        return compose(config_name="config", overrides=ovs)
    from fipwc_cli.composition import compose as standalone

    return standalone(ovs)


def _base_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:  # not under Hydra (tests call compare() directly)
        return []


def representative_run(df) -> int:
    """The run whose reward is closest to the study's mean (ties: the lowest run index)."""
    r = df["reward"].to_numpy()
    return int(df["run"].to_numpy()[int(np.argmin(np.abs(r - r.mean())))])


def compute(cfg: DictConfig, out: Path, base: list[str]) -> None:
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.montecarlo import run_study, spec_from_cfg
    from fipwc_cli.sim.episode import episode

    seeds = seed_runs(cfg)
    if seeds:
        store.write_json(out / "seeds.json", seeds)  # which studies are which method's seeds (the report reads it)
    seed_labels = {r["label"] for runs in seeds.values() for r in runs}
    for ovs in study_overrides(cfg, base):
        scfg = _compose(ovs)
        OmegaConf.set_struct(scfg, False)
        scfg.mc.progress = cfg.mc.progress
        scfg.mc.reuse_any_label = False  # each row keeps its own label (a seed may be the shipped policy)
        spec = spec_from_cfg(scfg)
        d = run_study(scfg, spec=spec)  # reuses a complete study of the same identity, and says so
        dest = out / "studies" / spec.study
        # With mc.studies_dir=<report>/studies (one folder per experiment) the study is already in place.
        if dest.resolve() != d.resolve():
            dest.mkdir(parents=True, exist_ok=True)
            for f in store.STUDY_FILES:
                shutil.copyfile(d / f, dest / f)
        df = store.read_results(d)
        if spec.controller in seed_labels:
            continue  # a training seed is summarised in seeds.md; its trajectories would only crowd the figures
        run = representative_run(df)
        sc = scenario_from_cfg(scfg)
        ctrl = controller_from_cfg(scfg, sc)  # built once: the episode and the estimates both reset it
        traj, res = episode(ctrl, sc, spec.seed, run)
        tdir = out / "trajectories"
        store.atomic_write(tdir / f"{spec.study}.parquet", lambda p, t=traj: t.to_parquet(p, index=False))
        store.write_json(tdir / f"{spec.study}.json", {
            "study": spec.study, "controller": spec.controller, "scenario": spec.scenario, "run": run,
            "seed": spec.seed, "reward": float(res.reward[0]), "study_mean": float(df["reward"].mean()),
            "F_max": sc.sim.F_max, "plant": OmegaConf.to_container(scfg.plant, resolve=True)})
        if ctrl.identifies and not df["open_loop_stable"].all():
            record_estimates(ctrl, sc, spec, df, tdir / "estimates")


def record_estimates(ctrl, sc, spec, df, folder: Path) -> None:
    """An online identifier's estimates over time on a representative open-loop-unstable run (the unstable run
    with the median reward), for the report's estimates figure: ``<study>.parquet`` (t, each parameter and its
    std) and ``<study>.json`` (the run, its true and nominal parameters, the redesign times)."""
    import pandas as pd

    from fipwc_cli.model.params import UNCERTAIN
    from fipwc_cli.sim.batch import rollout

    unst = df[~df["open_loop_stable"]].sort_values(["reward", "run"])
    run = int(unst["run"].iloc[len(unst) // 2])
    ctrl.record = True
    res = rollout(ctrl, sc, spec.seed, np.array([run]))
    th, sd = np.array(ctrl.history["theta"])[:, 0], np.array(ctrl.history["std"])[:, 0]
    est = pd.DataFrame({"t": sc.sim.dt * np.arange(th.shape[0]),
                        **{nm: th[:, j] for j, nm in enumerate(UNCERTAIN)},
                        **{f"{nm}_std": sd[:, j] for j, nm in enumerate(UNCERTAIN)}})
    store.atomic_write(folder / f"{spec.study}.parquet", lambda p: est.to_parquet(p, index=False))
    store.write_json(folder / f"{spec.study}.json", {
        "study": spec.study, "controller": spec.controller, "scenario": spec.scenario, "run": run,
        "seed": spec.seed, "reward": float(res.reward[0]),
        "truth": {nm: float(res.params[nm][0]) for nm in UNCERTAIN},
        "nominal": {nm: float(sc.plant.nominal_of(nm)) for nm in UNCERTAIN},
        "redesigns_s": [float(k * sc.sim.dt) for k in ctrl.schedule]})


def compare(cfg: DictConfig, out: Path, base_overrides: list[str] | None = None) -> Path:
    """Run the comparison into ``out`` (or re-render ``compare.from_dir`` into it); returns ``out``."""
    from fipwc_cli.report.render import render

    check_compare_config(cfg)
    out.mkdir(parents=True, exist_ok=True)
    store.write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    if cfg.compare.from_dir is not None:
        render(Path(cfg.compare.from_dir), out, allow_mixed=bool(cfg.compare.allow_mixed),
               figures=bool(cfg.compare.figures), resamples=int(cfg.mc.bootstrap))
    else:
        compute(cfg, out, _base_overrides() if base_overrides is None else base_overrides)
        render(out, out, allow_mixed=bool(cfg.compare.allow_mixed), figures=bool(cfg.compare.figures),
               resamples=int(cfg.mc.bootstrap))
    info(f"Report written to {out} (README.md links the tables and figures)")
    return out


def check(cfg: DictConfig) -> None:
    """The comparison's own options, then every study of it as ``fipwc mc`` would check it."""
    from fipwc_cli.builders import scenario_from_cfg
    from fipwc_cli.commands import mc
    from fipwc_cli.paths import check_writable

    check_writable(str(cfg.mc.studies_dir), "mc.studies_dir")
    check_compare_config(cfg)
    if cfg.compare.from_dir is None:
        for ovs in study_overrides(cfg, []):
            sub = _compose(ovs)
            scenario_from_cfg(sub)
            mc.check(sub)


run = compare
