"""The ``fipwc`` command line's shared options and the rules that turn them into Hydra overrides.

The lists in help texts come from ``conf/`` (the preset files each group ships), so they cannot go stale; a
test compares them with the controller registry. Reading them costs a directory listing: ``fipwc --help``
imports neither the registry nor torch.
"""

from __future__ import annotations

import typer

from fipwc_cli.paths import conf_dir

CONF_DIR = conf_dir()


def presets(group: str) -> list[str]:
    """The preset names of config group ``group`` that the package ships (``conf/<group>/*.yaml``)."""
    try:
        return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
    except OSError:
        return []


def compare_rows() -> list[str]:
    """The controller presets of ``fipwc compare``'s default comparison (``conf/compare/default.yaml``)."""
    import yaml

    try:
        return list(yaml.safe_load((CONF_DIR / "compare" / "default.yaml").read_text())["controllers"])
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return []


OVERRIDES = typer.Argument(None, help="Hydra overrides, e.g. controller=lqr disturbance=no_zdot sim.F_max=10",
                           show_default=False)
MULTIRUN = typer.Option(False, "-m", "--multirun", help="Sweep comma-separated overrides with Hydra's launcher.")
RUNS = typer.Option(None, "--runs", "-n", help="Monte Carlo runs per study (mc.runs).")
SEED = typer.Option(None, "--seed", help="Study seed (seed): run i draws from the stream (seed, i).")
CHUNK = typer.Option(None, "--chunk-size", help="Runs per Parquet part (mc.chunk_size).")
WORKERS = typer.Option(None, "--workers", help="Processes simulating chunks in parallel (mc.workers).")
RESUME = typer.Option(False, "--resume", help="Skip chunks already written (mc.resume=true).")
RERUN = typer.Option(False, "--rerun", help="Recompute a study even if a complete one is stored (mc.rerun=true).")
OUT = typer.Option(None, "--out", help="Folder for every output: run folders, studies/, models/ (out_dir).")
PROGRESS = typer.Option(True, "--progress/--no-progress", help="Show a progress bar.")
CONTROLLER = typer.Option(None, "--controller", "-c",
                          help=f"{' | '.join(presets('controller'))}, or a preset of OUT/conf/controller "
                               f"(controller=...).")
AGENT = typer.Option(None, "--agent", "-a",
                     help=f"{' | '.join(presets('agent'))}, or a preset of OUT/conf/agent (agent=...).")


def given(overrides: list[str] | None, key: str) -> str | None:
    """The value the last ``KEY=VALUE`` override (``+KEY``/``++KEY`` too) gives ``key``, or None."""
    found = None
    for ov in overrides or []:
        k, eq, v = ov.lstrip("+").partition("=")
        if eq and k == key:
            found = v.strip().strip("'\"")
    return found


def is_true(overrides, key: str) -> bool:
    return (given(overrides, key) or "").lower() == "true"


def fail(msg: str) -> None:
    typer.echo(f"Error: {msg}", err=True)
    raise typer.Exit(2)


def positive(name: str, v: int | None) -> None:
    if v is not None and v <= 0:
        example = {"workers": 2, "steps": 100000, "n_envs": 1}.get(name, 1000)
        fail(f"{name} must be a positive integer, got {v}; pass e.g. --{name.replace('_', '-')} {example}")


def one_controller(controller: str | None, overrides: list[str] | None) -> None:
    other = given(overrides, "controller")
    if controller is not None and other is not None and other != controller:
        fail(f"--controller {controller} and the override controller={other} contradict; pass one of them")


def as_overrides(pairs: dict[str, object]) -> list[str]:
    """``{key: value}`` as ``key=value`` overrides; None values are left out, booleans written lower-case."""
    out = []
    for k, v in pairs.items():
        if v is None:
            continue
        if isinstance(v, bool):
            v = str(v).lower()
        out.append(f"{k}={v}")
    return out


def quote(v: str) -> str:
    """Quote a path for a Hydra override (paths may hold '=', ',' or spaces)."""
    return "'" + v.replace("\\", "\\\\").replace("'", "\\'") + "'"


def out_override(out: str | None) -> dict[str, str]:
    """``--out DIR`` as the ``out_dir`` override (every output folder derives from it in conf/)."""
    if out is not None and not out.strip():
        fail("--out must name a folder, got an empty string; pass e.g. --out results/run1")
    return {"out_dir": quote(out)} if out else {}


def study_overrides(runs, seed, chunk_size, workers, resume, progress, rerun=False, out=None,
                    overrides=None) -> list[str]:
    """The study options shared by ``mc`` and ``evaluate`` as Hydra overrides (after checking them)."""
    if (resume or is_true(overrides, "mc.resume")) and (rerun or is_true(overrides, "mc.rerun")):
        fail("--resume continues a stored study and --rerun recomputes it from scratch: pass one of them")
    positive("runs", runs)
    positive("chunk_size", chunk_size)
    positive("workers", workers)
    return as_overrides({"mc.runs": runs, "seed": seed, "mc.chunk_size": chunk_size, "mc.workers": workers,
                         "mc.resume": resume or None, "mc.rerun": rerun or None,
                         "mc.progress": None if progress else False, **out_override(out)})


def agent_algo(overrides: list[str]) -> str | None:
    """The ``agent.algo`` that ``overrides`` compose to (a preset's defaults list followed, as Hydra does), or
    None when they do not compose (the launch then reports why, in one line)."""
    from fipwc_cli.composition import compose

    try:
        return str(compose(list(overrides)).agent.algo)
    except Exception:  # any composition error is reported by the launch's own checks
        return None


def raw_value(e, argv: list[str]) -> str | None:
    """The command-line text the user gave for the option a click error is about."""
    opts = getattr(getattr(e, "param", None), "opts", None) or []
    for i, a in enumerate(argv):
        for o in opts:
            if a == o and i + 1 < len(argv):
                return argv[i + 1]
            if a.startswith(o + "="):
                return a[len(o) + 1:]
    return None
