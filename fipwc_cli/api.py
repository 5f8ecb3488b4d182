"""fipwc from Python: the CLI's commands as functions, through the same code (composition, checks, engine).

    import fipwc_cli

    study = fipwc_cli.run_study(controller="pd", runs=10_000, seed=0, overrides=["disturbance=no_zdot"])
    study.results["reward"].mean(), study.summary["reward"]["ci95_low"], study.path
    traj = fipwc_cli.simulate(controller="lqr", run=3)          # one episode's trajectory (a DataFrame)
    ctrl = fipwc_cli.load_controller("shipped:ddpg")            # any controller, as the engine calls it
    env = fipwc_cli.make_env(disturbance="no_zdot")             # the Gymnasium env of a scenario

A study is the CLI's study: the same config gives the same study id, so a study made by ``fipwc mc`` is reused
here and the other way round. Bad arguments raise the CLI's one-line errors, as :class:`fipwc_cli.errors.FipwcError`
subclasses (:class:`~fipwc_cli.errors.ConfigError` for a config, before anything is written).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fipwc_cli.errors import ConfigError, FipwcError


@dataclass
class Study:
    """A stored Monte Carlo study: its folder and, read on first use, its per-run results and summary."""

    path: Path
    _results: Any = field(default=None, repr=False)

    @property
    def results(self):
        """One row per run (the results schema: reward, steps, diverged, the drawn parameters, ...)."""
        if self._results is None:
            from fipwc_cli.results import store

            self._results = store.read_results(self.path)
        return self._results

    @property
    def summary(self) -> dict:
        """``_summary.json``: mean, std, median, percentiles, diverged share, bootstrap CI of the mean."""
        return json.loads((self.path / "_summary.json").read_text())

    @property
    def study_id(self) -> str:
        return self.path.name


def _config(command: str, overrides: list[str]):
    """Compose and check ``overrides`` as the CLI does for ``command`` (one line on failure), then compose."""
    from fipwc_cli.composition import compose
    from fipwc_cli.validate import validate_overrides

    try:
        validate_overrides(command, overrides, False)
        return compose(overrides)
    except FipwcError:
        raise
    except Exception as e:  # Hydra's own errors: the CLI prints their first line
        text = str(e).strip()
        raise ConfigError(text.splitlines()[0] if text else type(e).__name__) from e


def _study_overrides(controller: str | None, runs: int | None, seed: int | None, out: str | Path | None,
                     overrides, **mc) -> list[str]:
    ovs = list(overrides or [])
    pairs = {"controller": controller, "mc.runs": runs, "seed": seed, "out_dir": None if out is None else
             f"'{Path(out)}'", **{f"mc.{k}": v for k, v in mc.items()}}
    for k, v in pairs.items():
        if v is not None:
            ovs.append(f"{k}={str(v).lower() if isinstance(v, bool) else v}")
    return ovs


def run_study(controller: str | None = "pd", runs: int | None = None, seed: int | None = None,
              overrides: list[str] | tuple[str, ...] = (), out: str | Path | None = "outputs", *,
              rerun: bool = False, resume: bool = False, progress: bool = False) -> Study:
    """Run (or reuse) the Monte Carlo study of ``controller`` (a preset of ``conf/controller``), as ``fipwc mc
    --controller CONTROLLER --runs RUNS --seed SEED --out OUT OVERRIDES...`` does; ``None`` keeps the config's
    default (10,000 runs, seed 0). Returns the :class:`Study`."""
    from fipwc_cli.montecarlo import run_study as _run

    cfg = _config("mc", _study_overrides(controller, runs, seed, out, overrides, rerun=rerun or None,
                                         resume=resume or None, progress=progress))
    return Study(Path(_run(cfg)))


def simulate(controller: str | None = "pd", run: int = 0, seed: int | None = None,
             overrides: list[str] | tuple[str, ...] = ()):
    """Run ``run`` of study ``seed`` under ``controller`` and return its trajectory, one row per time (the
    trajectory schema of ``fipwc simulate``: t, the states, force, disturbances, reward, alive); writes nothing."""
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.sim.episode import episode

    cfg = _config("simulate", [*_study_overrides(controller, None, seed, None, overrides), f"simulate.run={run}"])
    sc = scenario_from_cfg(cfg)
    traj, _ = episode(controller_from_cfg(cfg, sc), sc, int(cfg.seed), int(cfg.simulate.run))
    return traj


def compare(runs: int | None = None, seed: int | None = None, controllers: list[str] | None = None,
            scenarios: list[str] | None = None, overrides: list[str] | tuple[str, ...] = (),
            out: str | Path = "outputs/compare/api") -> Path:
    """``fipwc compare``: every (controller, scenario) study, Table 1 and the figures into ``out``; returns it.
    The studies go to ``<out_dir>/studies`` (``mc.studies_dir``; ``out_dir=...`` among ``overrides``), where
    ``fipwc mc`` and :func:`run_study` find and reuse them."""
    from fipwc_cli.commands.compare import compare as _compare

    ovs = _study_overrides(None, runs, seed, None, overrides)
    if controllers:
        ovs.append(f"compare.controllers=[{','.join(controllers)}]")
    if scenarios:
        ovs.append(f"compare.scenarios=[{','.join(scenarios)}]")
    return _compare(_config("compare", ovs), Path(out), ovs)


def load_controller(spec: str, overrides: list[str] | tuple[str, ...] = ()):
    """A controller as the engine calls it (:class:`fipwc_cli.controllers.base.Controller`): a preset name
    (``"pd"``, ``"adaptive"``), or a policy: a model file, an rl-zoo3 run folder or ``shipped:NAME``."""
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.cli_options import presets, quote

    ovs = [f"controller={spec}"] if spec in presets("controller") else ["controller=policy",
                                                                       f"controller.path={quote(spec)}"]
    cfg = _config("simulate", [*ovs, *overrides])
    return controller_from_cfg(cfg, scenario_from_cfg(cfg))


def make_env(**kwargs):
    """``gymnasium.make("fipwc/FIPWC-v0", **kwargs)``: e.g. ``make_env(disturbance="no_zdot", sim="unbounded")``
    (each config group by preset name, dict of overrides or dataclass; see :class:`fipwc_cli.env.FIPWCEnv`)."""
    import gymnasium as gym

    import fipwc_cli  # noqa: F401  (registers the env id)

    return gym.make("fipwc/FIPWC-v0", **kwargs)
