"""The bad-input matrix: every case gives one line naming the value and the fix, no traceback,
exit code 2 (the promise of docs/reliability.md for bad input), and no new files."""

import os
import re
import textwrap
from pathlib import Path

import pytest

from tests.conftest import in_process_runner, run_cli

FILE = "a_regular_file"  # created in the working directory; a folder "inside" it cannot be made

CASES = [
    # mc: types, signs, unknowns, NaN/inf
    (["mc", "--runs", "-1"], "runs must be a positive integer, got -1; pass e.g. --runs 1000"),
    (["mc", "--runs", "abc"], "Input should be a valid integer, unable to parse string as an integer (got 'abc'); "
                              "see `fipwc mc --help`"),
    (["mc", "mc.runs=0"], "runs must be a positive integer, got 0; pass e.g. --runs 1000"),
    (["mc", "--seed", "-1"], "seed must be a non-negative integer, got -1; pass e.g. --seed 0"),
    (["mc", "mc.chunk_size=0"], "mc.chunk_size must be a positive integer, got 0"),
    (["mc", "mc.workers=0"], "mc.workers must be a positive integer, got 0; pass e.g. --workers 2"),
    (["mc", "foo=1"], "unknown config key 'foo'; check its spelling: the config has keys seed, threads, out_dir,"),
    (["mc", "sim.Fmax=3"], "unknown config key 'sim.Fmax'; did you mean 'sim.F_max'? sim has keys dt, duration, F_max"),
    (["mc", "sim.dt=0"], "sim.dt must be a positive finite number, got 0.0; pass e.g. sim.dt=0.01"),
    (["mc", "sim.dt=1e-300"], "sim.duration / sim.dt gives 1e+301 steps per episode, more than "),
    (["mc", "sim.F_max=-5"], "sim.F_max must be a positive finite number, got -5.0; pass e.g. sim.F_max=20.0"),
    (["mc", "sim.F_max=inf"], "sim.F_max must be a positive finite number, got inf"),
    # sim.F_max: null is no limit (sim=unbounded); zero, negative, NaN and strings are refused everywhere
    (["mc", "sim.F_max=0"], "sim.F_max must be a positive finite number, got 0.0; pass e.g. sim.F_max=20.0, "
                            "or sim.F_max=null (sim=unbounded) for no limit"),
    (["mc", "sim.F_max=nan"], "sim.F_max must be a positive finite number, got nan; pass e.g. sim.F_max=20.0"),
    (["mc", "sim.F_max=abc"], "sim.F_max must be a number, got 'abc'; pass e.g. sim.F_max=20.0"),
    (["mc", "sim=unbounded", "sim.F_max=-inf"], "sim.F_max must be a positive finite number, got -inf"),
    (["simulate", "sim.F_max=-1"], "sim.F_max must be a positive finite number, got -1.0"),
    (["evaluate", "shipped:ddpg", "sim.F_max=nan"], "sim.F_max must be a positive finite number, got nan"),
    (["compare", "sim.F_max=0"], "sim.F_max must be a positive finite number, got 0.0"),
    (["train", "sim.F_max=abc"], "sim.F_max must be a number, got 'abc'; pass e.g. sim.F_max=20.0"),
    (["train", "sim.F_max=-2"], "sim.F_max must be a positive finite number, got -2.0"),
    (["mc", "sim.reward.weights=[1,2]"], "reward.weights must be 6 non-negative numbers"),
    # plant values that are finite but beyond float64's reach in the model (they used to crash mid-study)
    (["mc", "plant.k1=1e308"], "plant.k1=1e+308 is outside the sizes this model computes finitely (0 to 1e+09 N/m); "
                               "set plant.k1 within them"),
    (["mc", "plant.L=1e-300"], "plant.L=1e-300 is outside the sizes this model computes finitely (1e-06 to 1e+06 m)"),
    (["simulate", "plant.m_c=1e300"], "plant.m_c=1e+300 is outside the sizes this model computes finitely"),
    (["mc", "sim.reward.weights=[1e308,1,1,1,1,1]"], "sim.reward.weights=[1e+308, 1.0, 1.0, 1.0, 1.0, 1.0] and "
     "force_weight=0.1 with sim.reward.bound=1e+09 over 1,000 steps can overflow a run's reward (float64); lower "
     "the weights or sim.reward.bound"),
    (["train", "sim.reward.force_weight=1e308"], "can overflow a run's reward (float64)"),
    (["mc", "uncertainty.scale=1e308"], "uncertainty.scale=1e+308 is more than 1e+06, beyond which the draws leave "
                                        "the sizes the model computes finitely; pass e.g. uncertainty.scale=0.5"),
    (["mc", "controller=lqr", "plant.L=1e-6"], "the LQR design has no solution on this plant (The associated "
     "symplectic pencil has eigenvalues too close to the unit circle); check controller.Q, controller.R and the "
     "plant.* values"),
    (["mc", "controller=bogus"], "unknown controller preset 'bogus' (controller=bogus); choose one of "),
    (["mc", "controller.gains.kp_phi=nan"], "kp_phi must be a finite number"),
    (["mc", "controller.gains.kd_theta=inf"], "kd_theta must be a finite number"),
    (["mc", "+controller.gainz=1"], "unknown key(s) ['gainz'] for controller 'pd'; allowed: ['gains', 'label']"),
    (["mc", "plant.k1=-1"], "k1 must be non-negative, got -1.0; set plant.k1 to a non-negative number"),
    (["mc", "plant.m_c=nan"], "m_c must be finite, got nan; set plant.m_c to a finite number"),
    (["mc", "plant.L=inf"], "L must be finite, got inf; set plant.L to a finite number"),
    (["mc", "plant.m_t=abc"], "plant.m_t must be a number, got 'abc'; pass e.g. plant.m_t=0.019"),
    (["mc", "plant.tip_phi_gravity=maybe"], "plant.tip_phi_gravity must be true or false, got 'maybe'; pass e.g. "
                                            "plant.tip_phi_gravity=false"),
    (["mc", "disturbance.sigma_is=bogus"], "sigma_is must be 'diffusion' or 'stationary_std'"),
    (["mc", "disturbance.zdot.kappa=0"], "kappa must be positive"),
    (["mc", "uncertainty.spread=bogus"], "uncertainty.spread must be 'std' or 'variance'"),
    (["mc", "-m", "controller=pd,nope"], "unknown controller preset 'nope' (controller=nope); choose one of "),
    (["mc", f"mc.studies_dir={FILE}/studies"], "is a file, not a folder; pass --out DIR (or mc.studies_dir=DIR)"),
    # a key added with + must exist in the schema (Hydra's + would add it and fipwc would ignore it)
    (["mc", "+bogus=1"], "unknown config key 'bogus' in '+bogus=1'; check its spelling: the config has keys"),
    (["mc", "+mc.rnus=100"], "unknown config key 'mc.rnus' in '+mc.rnus=100'; did you mean 'mc.runs'?"),
    # every output folder: --out, and an explicit hydra.run.dir (Hydra would create it before any check)
    (["simulate", "--out", f"{FILE}/x"], f"out_dir='{FILE}/x' cannot be created: "),
    (["simulate", f"hydra.run.dir={FILE}/run"], f"hydra.run.dir='{FILE}/run' cannot be created"),
    (["mc", "--out", ""], "--out must name a folder, got an empty string; pass e.g. --out results/run1"),
    (["studies", "show", "no-such-study"], "no study 'no-such-study' in outputs/studies; `fipwc studies` lists"),
    (["mc", "--bogus-option"], "No such option: --bogus-option; see `fipwc mc --help`"),
    # simulate
    (["simulate", "--run", "-1"], "run must be a non-negative integer, got -1; pass e.g. --run 0"),
    (["simulate", "simulate.run=abc"], "simulate.run must be an integer, got 'abc'; pass e.g. simulate.run=0"),
    (["simulate", "sim.duration=-1"], "sim.duration must be a positive finite number, got -1.0; pass e.g. "
                                     "sim.duration=10.0"),
    # train
    (["train", "agent=bogus"], "unknown agent preset 'bogus' (agent=bogus); choose one of "),
    (["train", "--steps", "0"], "steps must be a positive integer, got 0; pass e.g. --steps 100000"),
    (["train", "agent.gamma=1.5"], "agent.gamma must be in (0, 1], got 1.5"),
    (["train", "train.device=tpu"], "train.device must be one of ['cpu', 'cuda', 'auto'], got 'tpu'"),
    (["train", "agent.actor_layers=[]"], "agent.actor_layers must be a non-empty list"),
    (["train", "agent.learning_rate=nan"], "agent.learning_rate must be a positive number"),
    (["train", "+agent.extra.bogus_kw=1"], "['bogus_kw'] that DDPG does not accept"),
    (["train", f"train.out_dir={FILE}/models"], "is a file, not a folder; pass --out DIR (or train.out_dir=DIR)"),
    (["train", "agent.features=[state,angels]"], "unknown feature 'angels' in agent.features (did you mean 'angles'?)"),
    (["train", "train.n_envs=0"], "train.n_envs must be a positive integer, got 0"),
    (["train", "agent.residual.base=bogus"], "unknown controller preset 'bogus'; choose one of "),
    (["train", "agent.residual.scale=-1"], "agent.residual.scale must be a positive number of newtons"),
    (["train", "agent=es", "agent.es.method=adam"], "agent.es.method must be 'openai' or 'cma'"),
    (["train", "agent=es", "+agent.es.bogus=1"], "unknown key(s) ['bogus'] in agent.es"),
    (["train", "agent=es", "agent.features=[raw]"], "agent=es needs agent.features"),
    (["evaluate", "pendulum.zip"], "does not match its feature set"),
    # evaluate: bad model files
    (["evaluate", "missing.zip"], "model file 'missing.zip' not found; train one with `fipwc train` or pass "
                                 "controller.path=PATH"),
    (["evaluate", "empty.zip"], "not a readable stable-baselines3 model"),
    (["evaluate", "truncated.zip"], "not a readable stable-baselines3 model"),
    (["evaluate", FILE], "not a readable stable-baselines3 model"),
    (["evaluate", "shipped:nope"], "no shipped policy 'nope'; available: "),
    (["mc", "-c", "ce_student", "controller.path=missing.npz"], "controller=ce_student: model file 'missing.npz' "
                                                                "not found; pass controller.path=PATH"),
    (["mc", "-c", "ce_student", "controller.path=truncated.zip"], "'truncated.zip' is not a student file"),
    (["mc", "-c", "ce_student", f"controller.path={FILE}"], f"{FILE!r} is not a student file"),
    (["evaluate", "truncated.zip", "--runs", "0"], "runs must be a positive integer, got 0; pass e.g. --runs 1000"),
    # compare
    (["compare", "--from", "no_such_dir"], "does not exist; pass a report folder"),
    (["compare", "--from", "report_corrupt"], "delete it and rerun with --resume to recompute it"),
    (["compare", "--from", "report_missing_study"], "has no results.parquet (missing or unfinished); rerun "
                                                   "`fipwc compare` without --from, or remove that folder"),
    (["compare", "--from", "empty_dir"], "no studies (results.parquet) under empty_dir; run `fipwc compare` or "
                                        "`fipwc mc` first"),
    (["compare", "--controllers", "pd,bogus"], "unknown controller preset 'bogus' (controller=bogus); choose one of "),
    (["compare", "--runs", "-5"], "runs must be a positive integer, got -5; pass e.g. --runs 1000"),
    # big numbers: checked before any work (the seed and the run index are int64 in the results; a study's rows
    # and a chunk's arrays must fit in memory), never a traceback after the simulation
    (["mc", "--runs", "99999999999999999999"], "run a larger study as several studies with different --seed"),
    (["mc", "--seed", "18446744073709551615", "--runs", "3"], "seed must be an integer in [0, 9,223,372,036,8"),
    (["mc", "seed=99999999999999999999", "--runs", "3"], "seed must be an integer in [0, 9,223,372,036,854,"),
    (["compare", "--seed", "99999999999999999999", "--runs", "3"], "seed must be an integer in [0, "),
    (["simulate", "--run", "99999999999999999999"], "simulate.run must be an integer in [0, 9,223,372,036,8"),
    (["simulate", "--run", "18446744073709551615"], "got 18446744073709551615; pass e.g. --run 0"),
    (["mc", "--chunk-size", "999999999999"], "mc.chunk_size must be an integer in [1, "),
    (["mc", "sim.duration=1e12", "--runs", "2"], "steps per episode, more than"),
    (["train", "--seed", "99999999999999999999"], "seed must be an integer in [0, "),
    # a forgotten option value names the option, not the next word
    (["mc", "--controller", "--out", "DIR"], "--controller needs a value, got the option --out; pass e.g. "),
    # a mapping's message says mapping, with an example that is itself a valid override
    (["mc", "controller=pd", "controller.gains=[1,2]"], "controller.gains must be a mapping {key:value,...}, got "
                                                       "'[1,2]'; pass e.g. controller.gains={kp_phi:"),
    # controller=ce_ilqr: a horizon ≤ 0, and the true plant without an oracle's label
    (["mc", "controller=ce_ilqr", "controller.horizon=0"], "controller.horizon must be an integer ≥ 1 (steps), got 0; "
     "e.g. controller.horizon=300"),
    (["mc", "controller=ce_ilqr_oracle", "controller.label=best"], "controller.plant=true is an oracle (it knows each "
     "run's drawn plant), so its label must say so: set controller.label to e.g. 'CE iLQR (true plant, oracle)'"),
    # controller=clairvoyant: an oracle must be labelled as one; its warm-start laws and IPOPT limits are checked
    (["mc", "controller=clairvoyant", "controller.label=best"], "controller=clairvoyant is an oracle (it knows each "
     "run's plant and whole disturbance path), so its label must say so, got controller.label='best'; e.g. "
     "controller.label='Clairvoyant bound (oracle)'"),
    (["mc", "controller=clairvoyant", "controller.warm_start=[nonlinear,bogus]"], "controller.warm_start must be a "
     "non-empty list of distinct laws from ['nonlinear', 'adaptive', 'adaptive_tight'], got ['nonlinear', 'bogus']; "
     "e.g. "),
    (["mc", "controller=clairvoyant", "controller.max_iter=0"], "controller.max_iter must be an integer ≥ 1 (IPOPT "
     "iterations), got 0; e.g. controller.max_iter=1000"),
    (["mc", "controller=clairvoyant", "controller.tol=0"], "controller.tol must be positive, got 0.0; e.g. "
     "controller.tol=1e-08"),
    (["mc", "controller=clairvoyant", "controller.tol=-1e-6"], "controller.tol must be positive, got -1e-06"),
    (["mc", "controller=clairvoyant", "controller.linear_solver=ma97"], "controller.linear_solver='ma97' does not "
     "work here (IPOPT: "),
]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A working directory holding the bad files the cases refer to."""
    d = tmp_path_factory.mktemp("bad")
    (d / FILE).write_text("not a folder, not a model")
    (d / "empty.zip").write_bytes(b"")
    (d / "truncated.zip").write_bytes(b"PK\x03\x04" + b"\x00" * 40)
    (d / "empty_dir").mkdir()
    import gymnasium as gym
    from stable_baselines3 import TD3

    TD3("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [8]}, buffer_size=10).save(d / "pendulum.zip")
    for name in ("report_corrupt", "report_missing_study"):
        s = d / name / "studies" / "pd-paper-000000000000"
        s.mkdir(parents=True)
        (s / "_identity.json").write_text("{}")
    (d / "report_corrupt" / "studies" / "pd-paper-000000000000" / "results.parquet").write_bytes(b"PAR1junk")
    return d


def _snapshot(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def test_there_are_at_least_30_cases():
    assert len(CASES) >= 30
    assert {c[0][0] for c in CASES} == {"mc", "simulate", "train", "evaluate", "compare", "studies"}


def _read_only_folder() -> Path | None:
    """A folder no process can create files in, root included (sysfs), or None where there is none."""
    import tempfile

    d = Path("/sys")
    try:
        with tempfile.TemporaryFile(dir=d):
            return None
    except OSError:
        return d if d.is_dir() else None


@pytest.mark.parametrize("args", [["simulate", "--out", "{ro}/fipwc"], ["simulate", "hydra.run.dir={ro}/run"],
                                  ["mc", "--runs", "3", "mc.studies_dir={ro}/studies"]])
def test_an_unwritable_place_is_one_line_naming_the_path_and_the_fix(workdir, args):
    """A read-only folder (here sysfs: even root cannot create files there) is refused before Hydra makes
    its run folder: no traceback, nothing written."""
    ro = _read_only_folder()
    if ro is None:
        pytest.skip("no read-only folder on this machine")
    before = _snapshot(workdir)
    r = run_cli([a.format(ro=ro) for a in args], workdir)
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"{ro}/" in err and "is not writable" in err and "pass --out DIR" in err, err
    assert _snapshot(workdir) == before


@pytest.mark.parametrize("args, fragment", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input(workdir, args, fragment, monkeypatch, capsys):
    """In this process (the checks are the same code; an interpreter start costs 1-3 s a case)."""
    before = _snapshot(workdir)
    code, out, err = in_process_runner(monkeypatch, capsys)(args, workdir)
    _one_line_and_nothing_written(workdir, before, code, out, err.strip(), fragment)


# The console script itself, on the cases whose text click writes (parsing) and one config check.
THROUGH_THE_SCRIPT = [c for c in CASES if c[0] in (["mc", "--runs", "abc"], ["mc", "--runs", "-1"],
                                                     ["mc", "sim.Fmax=3"])]


@pytest.mark.parametrize("args, fragment", THROUGH_THE_SCRIPT, ids=[" ".join(c[0]) for c in THROUGH_THE_SCRIPT])
def test_bad_input_through_the_console_script(workdir, args, fragment):
    before = _snapshot(workdir)
    r = run_cli(args, workdir)
    _one_line_and_nothing_written(workdir, before, r.returncode, r.stdout, r.stderr.strip(), fragment)


def _one_line_and_nothing_written(workdir, before, code, out, err, fragment):
    assert code == 2, (code, out, err)
    assert fragment in err, err
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("Error: ")
    assert _snapshot(workdir) == before  # nothing new: no outputs/, no partial files


def test_full_traceback_with_hydra_full_error(workdir):
    r = run_cli(["mc", "sim.dt=0"], workdir, env={"HYDRA_FULL_ERROR": "1"})
    assert r.returncode != 0 and "Traceback" in r.stderr  # a raw traceback: Python's exit code 1, not 2


@pytest.mark.parametrize("named", [True, False], ids=["error-names-the-file", "error-names-none"])
def test_disk_full_while_writing_is_one_line_and_leaves_no_partial_file(tmp_path, named):
    """A real CLI run whose Parquet writes fail with ENOSPC (injected through sitecustomize). A real full disk
    often raises from a write that names no file (a file object's write, pyarrow's stream): the message still
    names the file that could not be written."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(textwrap.dedent("""
        import errno, pyarrow.parquet as pq
        def full(table, where, *a, **k):
            with open(where, "wb") as f:
                f.write(b"PAR1 half")
            raise OSError(errno.ENOSPC, "No space left on device", *([str(where)] if NAMED else []))
        pq.write_table = full
    """).replace("NAMED", str(named)))
    env = {"PYTHONPATH": f"{inject}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    r = run_cli(["mc", "--runs", "4", "sim.duration=0.1", "--no-progress"], tmp_path, env=env)
    err = r.stderr.strip()
    assert r.returncode == 2, err
    assert "No space left on device" in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert "free some space" in err
    part = r"could not write \S*/studies/pd-paper-\w+/_parts/\S*part-00000\.parquet\S*: No space left"
    assert re.search(part, err), err
    parts = list((tmp_path / "outputs" / "studies").rglob("*.parquet*"))
    assert parts == []  # the half-written temporary was removed; nothing reads as complete


def test_write_error_that_is_not_a_full_disk_does_not_blame_disk_space(tmp_path):
    """A permission error (injected as EACCES) names its real cause, without "free some space"."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(textwrap.dedent("""
        import errno, pyarrow.parquet as pq
        def denied(table, where, *a, **k):
            raise OSError(errno.EACCES, "Permission denied", str(where))
        pq.write_table = denied
    """))
    env = {"PYTHONPATH": f"{inject}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    r = run_cli(["mc", "--runs", "4", "sim.duration=0.1", "--no-progress"], tmp_path, env=env)
    err = r.stderr.strip()
    assert r.returncode == 2, err
    assert "Permission denied" in err and "free some space" not in err and "choose another output folder" in err


def test_help_lists_come_from_the_registry_and_conf():
    """The --controller and --agent help texts and compare's row list are read from conf/, and every registered
    controller kind and algorithm has its preset there, so the help cannot go stale."""
    from typer.testing import CliRunner

    from fipwc_cli.algorithms import ALGORITHMS
    from fipwc_cli.cli import app
    from fipwc_cli.cli_options import compare_rows, presets
    from fipwc_cli.controllers.registry import CONTROLLERS

    assert set(CONTROLLERS) <= set(presets("controller")) and set(ALGORITHMS) <= set(presets("agent"))
    flat = lambda cmd: " ".join(CliRunner().invoke(app, [cmd, "--help"], terminal_width=400).output.split())  # noqa: E731
    assert " | ".join(presets("controller")) in flat("mc")
    assert " | ".join(presets("agent")) in flat("train")
    assert ", ".join(compare_rows()) in flat("compare") and compare_rows()[:3] == ["pd", "ddpg", "best"]


def test_an_unknown_preset_lists_presets_not_internal_schemas(workdir, monkeypatch, capsys):
    code, _, err = in_process_runner(monkeypatch, capsys)(["mc", "--controller", "bogus"], workdir)
    from fipwc_cli.cli_options import presets

    assert code == 2 and f"choose one of {', '.join(presets('controller'))}" in err and "_schema" not in err, err
