"""``fipwc simulate``: one episode to a trajectory Parquet (columns and units in docs/results.md) plus the
paper-style figures; prints the episode reward."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
from fipwc_cli.logs import info
from fipwc_cli.report import figures
from fipwc_cli.results.store import atomic_write, write_text
from fipwc_cli.sim.episode import episode


def simulate(cfg: DictConfig, out: Path) -> Path:
    """Replay run ``simulate.run`` of study ``seed``; writes into ``out`` and returns it."""
    sc = scenario_from_cfg(cfg)
    ctrl = controller_from_cfg(cfg, sc)
    run, seed = int(cfg.simulate.run), int(cfg.seed)
    traj, res = episode(ctrl, sc, seed, run)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    atomic_write(out / "trajectory.parquet", lambda p: traj.to_parquet(p, index=False))
    label = f"{ctrl.name}, {cfg.disturbance.name}, seed {seed} run {run}: reward {res.reward[0]:,.2f}"
    if res.diverged[0]:
        label += " (diverged)"
    figures.angles(traj, label, out / "angles.png")
    figures.force(traj, label, out / "force.png", F_max=sc.sim.F_max)
    figures.motion(traj, sc.plant, label, out / "motion.png")
    figures.disturbances(traj, f"OU disturbances, seed {seed} run {run}", out / "disturbances.png")
    if cfg.simulate.gif:
        figures.gif(traj, sc.plant, out / "episode.gif", stride=int(cfg.simulate.gif_stride), dt=sc.sim.dt)
    from fipwc_cli.report.figures import UNITS

    params = ", ".join(f"{k}={v[0]:.4g} {UNITS.get(k, '')}".rstrip() for k, v in res.params.items())
    nominal = ", ".join(f"{k}={sc.plant.nominal_of(k):.4g} {UNITS.get(k, '')}".rstrip() for k in res.params)
    figs = [("Angles", "angles.png"), ("Force", "force.png"), ("Motion", "motion.png"),
            ("OU disturbances", "disturbances.png")] + ([("Animation", "episode.gif")] if cfg.simulate.gif else [])
    write_text(out / "episode.md", f"# {label}\n\nSampled parameters: {params} (nominal: {nominal})\n\n"
                                   f"steps: {res.steps[0]} of {sc.sim.steps} (dt = {sc.sim.dt:g} s), diverged: "
                                   f"{bool(res.diverged[0])}\n\n"
                                   + "".join(f"- [{t}]({f})\n" for t, f in figs)
                                   + "\nThe trajectory (units: docs/results.md, \"Trajectory schema\"): "
                                     "[trajectory.parquet](trajectory.parquet)\n")
    info(f"Episode reward {res.reward[0]:,.4f} ({ctrl.name}, {cfg.disturbance.name}, seed {seed} run {run}, "
         f"{res.steps[0]} steps{', diverged' if res.diverged[0] else ''}; {params})")
    info(f"Trajectory and figures written to {out}")
    return out


def check(cfg: DictConfig) -> None:
    from fipwc_cli.errors import ConfigError

    if cfg.simulate.run < 0:
        raise ConfigError(f"simulate.run must be a non-negative integer, got {cfg.simulate.run}")
    controller_from_cfg(cfg)


run = simulate
