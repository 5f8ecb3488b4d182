"""A new controller and a new agent through the documented path alone (docs/development.md): one module, one
registry entry (its import and its line), one YAML. The module and the YAML are written to a temporary folder;
the registry is the real ``fipwc_cli/controllers/registry.py`` source with exactly those two lines edited (the
test checks the diff), loaded in place of the installed one; the real CLI runs in a subprocess (one per test,
running its commands in turn)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import pandas as pd

from tests.conftest import REPO

TOY_MODULE = '''
"""A toy law with memory: brake the cart, u = -gain * zdot [N], for the first `hold` steps of each run."""
from dataclasses import dataclass

import numpy as np

from fipwc_cli.controllers.base import Controller


@dataclass
class CartBrakeConf:
    name: str = "cart_brake"
    label: str | None = None
    gain: float = 1.0  # N*s/m
    hold: int = 1000  # steps


class CartBrake(Controller):
    def __init__(self, gain, hold):
        self.gain, self.hold = float(gain), int(hold)
        self.name = "cart_brake"
        self.reset(1)

    def reset(self, n):
        self.k = 0

    def __call__(self, x):
        self.k += 1
        return -self.gain * np.asarray(x)[:, 1] * (self.k <= self.hold)


def build(conf, sc):
    return CartBrake(conf.get("gain", 1.0), conf.get("hold", 1000))
'''

IMPORT_PREFIX = "from fipwc_cli.controllers import "
ENTRY_ANCHOR = '    ControllerKind("policy", '
# The two lines a developer writes in registry.py: the module in the import, and the entry (memory=True: it keeps
# state per run).
NEW_ENTRY = ('    ControllerKind("cart_brake", toy_law.CartBrakeConf, toy_law.build, title="Cart brake", memory=True),')


def patched_registry() -> str:
    src = (REPO / "fipwc_cli" / "controllers" / "registry.py").read_text()
    lines = src.splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith(IMPORT_PREFIX)]
    assert len(starts) == 1 and src.count(ENTRY_ANCHOR) == 1, "registry.py changed shape"
    i = starts[0]
    if lines[i].endswith("("):  # one module a line (ruff's isort past the line length): one more line
        close = next(j for j in range(i, len(lines)) if lines[j] == ")")
        new_lines = [*lines[:close], "    toy_law,", *lines[close:]]
        expected = ["+    toy_law,"]
    else:  # one line: the module appended to it
        new_lines = [*lines[:i], lines[i] + ", toy_law", *lines[i + 1:]]
        expected = ["-" + lines[i], "+" + lines[i] + ", toy_law"]
    out = "\n".join(new_lines) + "\n"
    out = out.replace(ENTRY_ANCHOR, NEW_ENTRY + "\n" + ENTRY_ANCHOR)
    import difflib

    diff = [ln for ln in difflib.unified_diff(src.splitlines(), out.splitlines(), lineterm="", n=0)
            if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]
    assert diff == [*expected, "+" + NEW_ENTRY], diff
    return out


LAUNCHER = '''
import sys
import types

import fipwc_cli.controllers

# the module lives in the temporary folder, as if it were fipwc_cli/controllers/toy_law.py
fipwc_cli.controllers.__path__.append({tmp!r})
name = "fipwc_cli.controllers.registry"
registry = types.ModuleType(name)
registry.__file__ = {registry_file!r}
sys.modules[name] = registry
exec(compile(open({patched!r}).read(), registry.__file__, "exec"), registry.__dict__)

from fipwc_cli.algorithms import ALGORITHMS, Algorithm

# the algorithm's entry, as its one line in fipwc_cli/algorithms.py
ALGORITHMS["td3_slow"] = Algorithm("td3_slow", "TD3", actor="td3", policy_module="stable_baselines3.td3.policies",
                                   defaults={{"policy_delay": 4}})
import json

from fipwc_cli.cli import main

# each argument is one command line (a JSON list): run in turn in this one process, each ended by a marker line
# with its exit code on both streams (one interpreter start for all of a test's commands)
for i, argv in enumerate(sys.argv[1:]):
    try:
        main(json.loads(argv))
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 0 if e.code is None else print(e.code, file=sys.stderr) or 1
    for f in (sys.stdout, sys.stderr):
        print(f"\\n{END} {{i}} {{code}}", file=f, flush=True)
'''
END = "@@fipwc-command-done@@"


def _setup(tmp_path):
    (tmp_path / "toy_law.py").write_text(TOY_MODULE)
    conf = tmp_path / "conf"
    shutil.copytree(REPO / "conf", conf)
    (conf / "controller" / "brake_hard.yaml").write_text(textwrap.dedent("""\
        defaults:
          - cart_brake_schema
          - _self_
        name: cart_brake
        label: brake_hard
        gain: 3.0
    """))
    (conf / "agent" / "slow_td3.yaml").write_text(textwrap.dedent("""\
        defaults:
          - td3
          - _self_
        name: slow_td3
        algo: td3_slow
    """))
    (tmp_path / "registry_patched.py").write_text(patched_registry())
    (tmp_path / "launch.py").write_text(LAUNCHER.format(
        tmp=str(tmp_path), patched=str(tmp_path / "registry_patched.py"),
        registry_file=str(REPO / "fipwc_cli" / "controllers" / "registry.py"), END=END))

    def run(*commands: list[str]) -> list[subprocess.CompletedProcess]:
        """Each command (fipwc's arguments) in turn, in one fresh interpreter with the patched registry."""
        env = {"FIPWC_CONF_DIR": str(conf), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
        r = subprocess.run([sys.executable, str(tmp_path / "launch.py"), *map(json.dumps, commands)], cwd=tmp_path,
                           env=env, capture_output=True, text=True, timeout=600)
        outs, errs = (text.split(f"\n{END} ") for text in (r.stdout, r.stderr))
        assert len(outs) == len(errs) == len(commands) + 1, (r.returncode, r.stderr[-3000:])
        done = []
        for i, args in enumerate(commands):
            code = int(errs[i + 1].split("\n", 1)[0].split()[1])
            out, err = (parts[i].split("\n", 1)[1] if i else parts[i] for parts in (outs, errs))
            done.append(subprocess.CompletedProcess(args, code, out, err))
        return done

    return run


def test_a_toy_controller_runs_in_mc_and_is_a_classical_row_of_compare(tmp_path):
    run = _setup(tmp_path)
    r, bad_mc, bad_train, r2 = run(
        ["mc", "--controller", "brake_hard", "--runs", "6", "--no-progress", "sim.duration=0.3", "threads=1"],
        ["mc", "--controller", "brake_hard", "controller.gian=2", "--runs", "2", "--no-progress"],
        ["train", "agent=ddpg", "agent.residual.base=brake_hard", "--no-progress"],
        ["compare", "--runs", "6", "--controllers", "brake_hard,pd", "--no-progress", "sim.duration=0.3",
         "mc.bootstrap=10", "compare.figures=false", "threads=1"])
    assert r.returncode == 0, r.stderr
    (study,) = (tmp_path / "outputs" / "studies").glob("brake_hard-paper-*")
    assert len(pd.read_parquet(study / "results.parquet")) == 6
    assert bad_mc.returncode == 2 and "gian" in bad_mc.stderr  # its schema is registered: a typo fails at composition
    # Its memory flag is read: an SB3 residual on a law with per-run memory is refused in one line.
    assert bad_train.returncode == 2 and "keeps per-run memory" in bad_train.stderr, bad_train.stderr
    r = r2
    assert r.returncode == 0, r.stderr
    (report,) = (tmp_path / "outputs" / "compare").glob("*/*")
    t = pd.read_csv(report / "table1.csv")
    rows = t[t["controller"] == "brake_hard"]["Control System"].tolist()
    assert rows == ["Cart brake (brake_hard) no d_ż", "Cart brake (brake_hard)"]  # classical, its own label
    assert t[t["controller"] == "brake_hard"]["Paper Average"].isna().all()  # no paper row is put beside it


def test_a_toy_agent_trains_and_evaluates(tmp_path):
    run = _setup(tmp_path)
    d = tmp_path / "outputs" / "models" / "slow_td3-seed0"
    r, r2 = run(["train", "agent=slow_td3", "--steps", "300", "--no-progress", "agent.learning_starts=100",
                 "train.eval_freq=200", "train.eval_runs=4", "train.tensorboard=false", "threads=1"],
                ["evaluate", str(d / "model.zip"), "--runs", "4", "--no-progress", "sim.duration=0.3", "threads=1"])
    assert r.returncode == 0, r.stderr
    assert (d / "model.zip").is_file()
    r = r2
    assert r.returncode == 0, r.stderr
