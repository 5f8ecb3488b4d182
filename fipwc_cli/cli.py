"""The ``fipwc`` command line: Typer options become Hydra overrides, Hydra runs the job.

``fipwc mc --runs 10000 --controller pd`` is ``mc.runs=10000 controller=pd``; any
positional argument is passed to Hydra as an override (``sim.F_max=10``,
``disturbance=no_zdot``), and ``-m`` sweeps through Hydra's launcher. Before
Hydra creates any output folder, the config is composed and checked here, so bad
input gives a one-line error, exit code 2 and no files.

At start-up this module imports Typer and :mod:`fipwc_cli.paths`; importing the package also registers the
Gymnasium env (gymnasium and numpy). Everything else is imported when a command runs, so ``fipwc --help``
never imports torch.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer

from fipwc_cli.cli_options import (
    AGENT,
    CHUNK,
    CONF_DIR,
    CONTROLLER,
    MULTIRUN,
    OUT,
    OVERRIDES,
    PROGRESS,
    RERUN,
    RESUME,
    RUNS,
    SEED,
    WORKERS,
    agent_algo,
    as_overrides,
    compare_rows,
    fail,
    given,
    is_true,
    one_controller,
    out_override,
    positive,
    quote,
    raw_value,
    study_overrides,
)


def _groups_help() -> str:
    try:
        groups = sorted(p.name for p in CONF_DIR.iterdir() if p.is_dir())
        parts = [f"  {g}: {', '.join(sorted(f.stem for f in (CONF_DIR / g).glob('*.yaml')))}" for g in groups]
    except OSError:
        return ""
    # "\b" stops click from re-wrapping the list into one paragraph.
    return "\b\nConfig groups (pick with GROUP=OPTION, e.g. disturbance=no_zdot):\n" + "\n".join(parts)


app = typer.Typer(
    add_completion=False, no_args_is_help=True, rich_markup_mode=None,
    help="fipwc: robust control versus reinforcement learning on a flexible inverted pendulum on a cart.\n\n"
         "Every command takes Hydra overrides as arguments (key=value, group=option); "
         "-m/--multirun sweeps comma-separated values; `fipwc CMD --help` lists a command's options; "
         "`fipwc --version` prints the version.\n\n"
         + _groups_help(),
)

def launch(command: str, overrides: list[str], multirun: bool) -> None:
    """Check the config, then run ``command`` under Hydra (a real run: output dir, .hydra/, launchers)."""
    from fipwc_cli.validate import validate_overrides

    try:
        validate_overrides(command, overrides, multirun)
    except Exception as e:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__)
    import hydra

    from fipwc_cli.composition import launcher_overrides, searchpath_overrides
    from fipwc_cli.config import register_configs
    from fipwc_cli.tasks import hydra_task

    register_configs()
    argv = [f"fipwc-{command}", *overrides, *searchpath_overrides(overrides), *launcher_overrides(overrides, multirun),
            f"hydra.job.name={command}"]
    if multirun:
        argv.append("--multirun")
    old = sys.argv
    sys.argv = argv
    try:
        hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")(hydra_task)()
    finally:
        sys.argv = old


@app.command()
def mc(
    overrides: list[str] | None = OVERRIDES,
    runs: int | None = RUNS,
    controller: str | None = CONTROLLER,
    seed: int | None = SEED,
    chunk_size: int | None = CHUNK,
    workers: int | None = WORKERS,
    resume: bool = RESUME,
    rerun: bool = RERUN,
    out: str | None = OUT,
    progress: bool = PROGRESS,
    multirun: bool = MULTIRUN,
) -> None:
    """Run a Monte Carlo study of one controller: results.parquet, _summary.json and _summary.md.

    A complete stored study of the same config is reused (and says so); --rerun recomputes it.

    Example: fipwc mc --runs 10000 --controller pd disturbance=no_zdot
    """
    one_controller(controller, overrides)
    ovs = [*(overrides or []), *as_overrides({"controller": controller}),
           *study_overrides(runs, seed, chunk_size, workers, resume, progress, rerun, out, overrides)]
    launch("mc", ovs, multirun)


@app.command()
def simulate(
    overrides: list[str] | None = OVERRIDES,
    controller: str | None = CONTROLLER,
    seed: int | None = SEED,
    run: int | None = typer.Option(None, "--run", help="Run index i: replays run i of study (seed, i)."),
    gif: bool = typer.Option(False, "--gif", help="Also write an animated GIF."),
    out: str | None = OUT,
    multirun: bool = MULTIRUN,
) -> None:
    """Simulate one episode: trajectory Parquet plus angle, force, motion and disturbance figures.

    Example: fipwc simulate --controller lqr --run 3 disturbance=no_zdot
    """
    if run is not None and run < 0:
        fail(f"run must be a non-negative integer, got {run}; pass e.g. --run 0")
    one_controller(controller, overrides)
    ovs = [*(overrides or []), *as_overrides({"controller": controller, "seed": seed, "simulate.run": run,
                                     "simulate.gif": gif or None, **out_override(out)})]
    launch("simulate", ovs, multirun)


@app.command()
def train(
    overrides: list[str] | None = OVERRIDES,
    agent: str | None = AGENT,
    steps: int | None = typer.Option(None, "--steps", help="Training steps (agent.total_timesteps)."),
    seed: int | None = typer.Option(None, "--seed", help="Training seed (seed)."),
    device: str | None = typer.Option(None, "--device", help="cpu | cuda | auto (train.device)."),
    n_envs: int | None = typer.Option(None, "--n-envs", help="Envs stepped together (train.n_envs)."),
    resume: bool = typer.Option(False, "--resume", help="Continue from the last checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run of the same agent and seed."),
    out: str | None = OUT,
    progress: bool = PROGRESS,
    multirun: bool = MULTIRUN,
) -> None:
    """Train an agent (stable-baselines3) on fipwc/FIPWC-v0, with evaluation, checkpoints and logs.

    Example: fipwc train agent=ddpg seed=1
    """
    positive("steps", steps)
    positive("n_envs", n_envs)
    if (resume or is_true(overrides, "train.resume")) and (overwrite or is_true(overrides, "train.overwrite")):
        fail("--resume continues a run and --overwrite replaces it: pass one of them")
    name = agent or given(overrides, "agent")
    if agent and given(overrides, "agent") not in (None, agent):
        fail(f"--agent {agent} and the override agent={given(overrides, 'agent')} contradict; pass one of them")
    if steps is not None and agent_algo([*(overrides or []), *([f"agent={agent}"] if agent else [])]) == "es":
        fail(f"agent={name or 'es'} trains for agent.es.generations, not --steps (which it would ignore): drop "
             f"--steps and pass e.g. agent.es.generations=150")
    ovs = [*(overrides or []), *as_overrides({"agent": agent, "agent.total_timesteps": steps, "seed": seed,
                                     "train.device": device, "train.n_envs": n_envs,
                                     "train.resume": resume or None, "train.overwrite": overwrite or None,
                                     "train.progress": None if progress else False, **out_override(out)})]
    launch("train", ovs, multirun)


@app.command()
def evaluate(
    model_path: str = typer.Argument(..., help="A trained SB3 model (.zip), its run folder, or shipped:NAME."),
    overrides: list[str] | None = OVERRIDES,
    runs: int | None = RUNS,
    seed: int | None = SEED,
    label: str | None = typer.Option(None, "--label", help="Name of the policy in results (controller.label)."),
    chunk_size: int | None = CHUNK,
    workers: int | None = WORKERS,
    resume: bool = RESUME,
    rerun: bool = RERUN,
    out: str | None = OUT,
    progress: bool = PROGRESS,
    multirun: bool = MULTIRUN,
) -> None:
    """Run the Monte Carlo study of a trained policy (same options and outputs as `fipwc mc`).

    Example: fipwc evaluate outputs/models/ddpg-seed0/model.zip --runs 10000 disturbance=no_zdot
    """
    ovs = ["controller=policy", f"controller.path={quote(model_path)}",
           *([f"controller.label={label}"] if label else []), *(overrides or []),
           *study_overrides(runs, seed, chunk_size, workers, resume, progress, rerun, out, overrides)]
    launch("evaluate", ovs, multirun)


@app.command(help=f"Reproduce the paper's Table 1 and figures, with and without d_ż. Rows by default (compare."
                  f"controllers): {', '.join(compare_rows())}.\n\nExample: fipwc compare --runs 1000          "
                  f"(fipwc compare --from outputs/compare/... re-renders)")
def compare(
    overrides: list[str] | None = OVERRIDES,
    runs: int | None = RUNS,
    seed: int | None = SEED,
    controllers: str | None = typer.Option(None, "--controllers",
                                           help="Comma list: presets or LABEL@PATH (compare.controllers)."),
    scenarios: str | None = typer.Option(None, "--scenarios", help="Comma list of disturbance presets."),
    from_dir: str | None = typer.Option(None, "--from", help="Re-render from Parquet studies, no simulation."),
    allow_mixed: bool = typer.Option(False, "--allow-mixed", help="Allow studies with different configs."),
    seeds: list[str] | None = typer.Option(None, "--seeds", help="METHOD=RUNS: a learned method over its training "
                                           "seeds (RUNS: comma list of run-folder globs or shipped:NAME; "
                                           "repeatable); writes seeds.md (compare.seeds)."),
    out: str | None = OUT,
    progress: bool = PROGRESS,
    multirun: bool = MULTIRUN,
) -> None:
    """Reproduce the paper's Table 1 and figures (the help text is the decorator's: its rows come from conf/)."""
    positive("runs", runs)
    src = from_dir or given(overrides, "compare.from_dir")
    if src and src != "null":
        ignored = [o for o, v in (("--runs", runs), ("--seed", seed), ("--controllers", controllers),
                                  ("--scenarios", scenarios)) if v is not None]
        ignored += [k for k in ("mc.runs", "seed", "compare.controllers", "compare.scenarios", "controller",
                                "disturbance") if given(overrides, k) is not None]
        if ignored:
            fail(f"--from {src} re-renders the stored studies as they are, so {', '.join(ignored)} would be "
                 f"ignored: drop {'it' if len(ignored) == 1 else 'them'} (or compute new studies without --from)")
    ovs = [*(overrides or []),
           *as_overrides({"mc.runs": runs, "seed": seed,
                 "compare.controllers": f"[{controllers}]" if controllers else None,
                 "compare.scenarios": f"[{scenarios}]" if scenarios else None,
                 "compare.from_dir": quote(from_dir) if from_dir else None,
                 "compare.allow_mixed": allow_mixed or None, "mc.progress": None if progress else False,
                 **out_override(out)})]
    for entry in seeds or []:
        method, _, runs_ = entry.partition("=")
        if not method.isidentifier() or not runs_:
            fail(f"--seeds takes METHOD=RUNS (e.g. --seeds 'es=outputs/models/es-seed*'), got {entry!r}")
        ovs.append(f"+compare.seeds.{method}={quote(runs_)}")
    launch("compare", ovs, multirun)


@app.command()
def tune(
    target: str = typer.Argument(..., help="pd | nonlinear (controller gains) | es | ddpg (training "
                                           "hyper-parameters); search space: conf/tune/TARGET.yaml."),
    overrides: list[str] | None = OVERRIDES,
    trials: int | None = typer.Option(None, "--trials", help="Trials to run now (tune.trials); a rerun adds more."),
    runs: int | None = typer.Option(None, "--runs", "-n", help="MC runs per scenario per evaluation (tune.runs)."),
    seed: int | None = typer.Option(None, "--seed", help="Tuning seed (tune.seed; not 0, the evaluation seed)."),
    storage: str | None = typer.Option(None, "--storage", help="Optuna RDB URL (tune.storage; default "
                                                               "sqlite:///outputs/tune/<name>.db)."),
    n_jobs: int | None = typer.Option(None, "--n-jobs", help="Worker processes sharing the study (tune.n_jobs)."),
    out: str | None = OUT,
    multirun: bool = MULTIRUN,
) -> None:
    """Tune controller gains or training hyper-parameters with Optuna; the best becomes a preset in OUT/conf/.

    Example: fipwc tune pd --trials 50 --runs 200 sim=unbounded   (then: fipwc mc --controller pd_retuned)
    """
    positive("trials", trials)
    positive("runs", runs)
    positive("n_jobs", n_jobs)
    known = sorted(p.stem for p in (CONF_DIR / "tune").glob("*.yaml"))
    if target not in known:
        fail(f"unknown tune target {target!r}; choose one of {', '.join(known)} (e.g. fipwc tune pd)")
    ovs = [f"+tune={target}", *(overrides or []),
           *as_overrides({"tune.trials": trials, "tune.runs": runs, "tune.seed": seed, "tune.n_jobs": n_jobs,
                 "tune.storage": quote(storage) if storage else None}), *as_overrides(out_override(out))]
    launch("tune", ovs, multirun)  # launch checks storage, seed and search space before any file is made


studies_app = typer.Typer(help="List the stored Monte Carlo studies (id, controller, scenario, runs, mean, date); "
                               "`fipwc studies show ID` prints one summary.")
app.add_typer(studies_app, name="studies")
STUDIES_DIR = typer.Option(None, "--studies-dir", help="The studies folder (default: outputs/studies, or "
                                                       "OUT/studies with --out).")


def _studies_dir(studies_dir: str | None, out: str | None) -> Path:
    return Path(studies_dir) if studies_dir else Path(out or "outputs") / "studies"


@studies_app.callback(invoke_without_command=True)
def studies(ctx: typer.Context, studies_dir: str | None = STUDIES_DIR, out: str | None = OUT) -> None:
    """List the stored Monte Carlo studies, newest first (no Hydra run folder is made).

    Example: fipwc studies          (fipwc studies show pd-paper-1a2b prints one)
    """
    ctx.obj = (studies_dir, out)
    if ctx.invoked_subcommand is None:
        from fipwc_cli.commands.studies import list_command
        from fipwc_cli.errors import FipwcError

        try:
            list_command(_studies_dir(studies_dir, out))
        except FipwcError as e:
            fail(str(e))


@studies_app.command("show")
def studies_show(ctx: typer.Context,
                 study_id: str = typer.Argument(..., help="A study id from `fipwc studies` (or a unique prefix)."),
                 studies_dir: str | None = STUDIES_DIR, out: str | None = OUT) -> None:
    """Print one stored study's summary (mean, std, median, percentiles, diverged, CI) and its folder."""
    from fipwc_cli.commands.studies import show_command
    from fipwc_cli.errors import FipwcError as StudyError

    parent = ctx.obj or (None, None)
    try:
        show_command(_studies_dir(studies_dir or parent[0], out or parent[1]), study_id)
    except StudyError as e:
        fail(str(e))


def option_without_value(argv: list[str]) -> str | None:
    """A value-taking option followed by another option of the same command (``--controller --out DIR``: the
    value was forgotten, and click would take ``--out`` as the controller and ``DIR`` as an override)."""
    from itertools import pairwise

    cmd = typer.main.get_command(app)
    for name in (a for a in argv if not a.startswith("-")):
        if name in (getattr(cmd, "commands", None) or {}):
            cmd = cmd.commands[name]
        else:
            break
    options = [p for p in cmd.params if p.param_type_name == "option"]  # typer's click, whichever it vendors
    takes = {o for p in options if not p.is_flag for o in p.opts}
    known = {o for p in options for o in (*p.opts, *p.secondary_opts)}
    for a, b in pairwise(argv):
        if a in takes and b.split("=", 1)[0] in known:
            return (f"{a} needs a value, got the option {b}; pass e.g. {a} VALUE {b} ... "
                    f"(see `fipwc {cmd.name} --help`)")
    return None


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: click's usage errors become one line and exit code 2."""
    from typer.exceptions import Abort, Exit, TyperException

    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        argv = ["--help"]
    if argv in (["--version"], ["-V"]):
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"fipwc {version('fipwc')}")
        except PackageNotFoundError:  # a source tree that was never installed
            typer.echo("fipwc (not installed)")
        return
    missing = option_without_value(argv)
    if missing:
        typer.echo(f"Error: {missing}", err=True)
        sys.exit(2)
    try:
        rv = app(args=argv, prog_name="fipwc", standalone_mode=False)
        # Without standalone mode an Exit(code) inside a command comes back as the return value.
        if isinstance(rv, int) and rv:
            sys.exit(rv)
    except Exit as e:
        sys.exit(e.exit_code)
    except TyperException as e:
        msg = " ".join(e.format_message().split())
        raw = raw_value(e, argv)
        if raw is not None and repr(raw) not in msg:
            msg += f" (got {raw!r})"
        known = {c.name or c.callback.__name__ for c in app.registered_commands} | {
            g.name for g in app.registered_groups}
        cmd = next((a for a in argv if not a.startswith("-")), "")
        where = f"fipwc {cmd} --help" if cmd in known else "fipwc --help"
        typer.echo(f"Error: {msg.rstrip('.')}; see `{where}`", err=True)
        sys.exit(2)
    except Abort:
        typer.echo("Aborted.", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
