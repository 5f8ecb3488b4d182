"""The field's loops on fipwc: SB3's model.predict through fipwc_cli.interop.PolicyInputs reproduces `fipwc
evaluate` run for run, and the env id works from a fresh interpreter: with the package prefix anywhere, by its plain id
through the hook that the installed .pth file runs (_fipwc_gymnasium; the installed wheel: tests/cli/test_wheel.py)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import fipwc_cli
from fipwc_cli.interop import PolicyInputs, model_file
from tests.conftest import REPO

RUNS, SEED = 20, 0


def _sb3_returns(spec: str, overrides: dict | None = None, runs: int = RUNS) -> np.ndarray:
    from stable_baselines3 import DDPG

    path = model_file(spec)
    model = DDPG.load(path, device="cpu")
    env = PolicyInputs(gym.make("fipwc/FIPWC-v0", **(overrides or {})), path)
    out = []
    for i in range(runs):
        obs, _ = env.reset(seed=SEED, options={"run": i})
        total, done = 0.0, False
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(a)
            total, done = total + r, term or trunc
        out.append(total)
    return np.array(out)


def _fipwc_returns(spec: str, precision: str, overrides: list[str] = (), runs: int = RUNS) -> np.ndarray:
    from fipwc_cli.builders import controller_from_cfg, scenario_from_cfg
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.validate import compose

    cfg = compose(["controller=policy", f"controller.path={spec}", f"controller.precision={precision}", *overrides])
    sc = scenario_from_cfg(cfg)
    return rollout(controller_from_cfg(cfg, sc), sc, SEED, np.arange(runs)).reward


@pytest.mark.parametrize(("spec", "runs"), [("shipped:ddpg", RUNS), ("shipped:best", 3)])
def test_model_predict_through_the_wrapper_reproduces_fipwc_evaluate_run_for_run(spec, runs):
    """The shipped DDPG (18 inputs, its action map) on 20 runs, the shipped residual on the nonlinear law on 3."""
    got = _sb3_returns(spec, runs=runs)
    np.testing.assert_allclose(got, _fipwc_returns(spec, "float32", runs=runs), rtol=1e-9)
    # fipwc's default float64 actor rounds otherwise; the closed loop amplifies it (up to 0.16% on a run here)
    np.testing.assert_allclose(got, _fipwc_returns(spec, "float64", runs=runs), rtol=5e-3)


def test_the_wrapper_takes_the_envs_scenario():
    got = _sb3_returns("shipped:ddpg", {"disturbance": "no_zdot"}, runs=3)
    want = _fipwc_returns("shipped:ddpg", "float32", ["disturbance=no_zdot"], runs=3)
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_the_env_id_with_the_package_prefix_needs_no_prior_import():
    """`fipwc_cli:fipwc/FIPWC-v0` imports the package itself, whether or not the .pth file's hook is installed."""
    code = ("import gymnasium as gym; e = gym.make('fipwc_cli:fipwc/FIPWC-v0'); o, _ = e.reset(seed=0); "
            "print(o.shape)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "(6,)", r.stderr


def test_the_hook_registers_the_same_spec_as_the_package():
    """The .pth file's hook and `import fipwc_cli` register one spec: whichever comes first, the other keeps it."""
    import _fipwc_gymnasium as hook

    spec = gym.spec(hook.ENV_ID)
    assert hook.ENV_ID == fipwc_cli.ENV_ID
    assert {k: getattr(spec, k) for k in hook.SPEC} == hook.SPEC


HOOK = f"import sys; sys.path.insert(0, {str(REPO)!r}); import _fipwc_gymnasium as h; "


@pytest.mark.parametrize("code", [
    # installed at start (as the .pth file does): registered when gymnasium is imported, fipwc_cli not imported
    HOOK + "h.install(); import gymnasium as g; s = g.spec('fipwc/FIPWC-v0'); assert 'fipwc_cli' not in sys.modules; "
           "assert h._Finder not in sys.meta_path; import fipwc_cli; assert g.registry['fipwc/FIPWC-v0'] is s",
    # gymnasium imported before the hook: it registers at once
    "import gymnasium as g; " + HOOK + "h.install(); assert 'fipwc/FIPWC-v0' in g.registry",
    # `import fipwc_cli` first: the hook finds the id registered and leaves it
    HOOK + "h.install(); import fipwc_cli, gymnasium as g; s = g.spec('fipwc/FIPWC-v0'); h.register(); "
           "assert g.registry['fipwc/FIPWC-v0'] is s",
])
def test_the_hook_registers_once_and_imports_nothing_of_fipwc(code):
    r = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=120)
    assert (r.returncode, r.stderr) == (0, ""), r.stderr


def test_a_failing_registration_warns_and_leaves_the_gymnasium_import_alone():
    code = (HOOK + "h.register = lambda: 1 / 0; h.install(); import gymnasium; "
            "print('CartPole-v1' in gymnasium.registry, 'fipwc/FIPWC-v0' in gymnasium.registry)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.split() == ["True", "False"], r.stderr
    assert "RuntimeWarning: fipwc could not register fipwc/FIPWC-v0 with Gymnasium (ZeroDivisionError" in r.stderr

@pytest.mark.slow
def test_rl_zoo3_trains_on_the_shipped_hyperparameters_and_fipwc_evaluates_the_run(tmp_path, in_process):
    """The documented command, as written: rl-zoo3 finds the env through --gym-packages and trains TD3 on the
    shipped hyperparameter file (300 steps here); `fipwc evaluate` scores the run folder with its VecNormalize."""
    pytest.importorskip("rl_zoo3")
    from fipwc_cli.interop import zoo_hyperparams

    r = subprocess.run([sys.executable, "-m", "rl_zoo3.train", "--algo", "td3", "--env", "fipwc/FIPWC-v0",
                        "--gym-packages", "fipwc_cli", "--conf-file", str(zoo_hyperparams("td3")), "-n", "300",
                        "--eval-freq", "-1", "--hyperparams", "learning_starts:100"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    run = tmp_path / "logs" / "td3" / "fipwc-FIPWC-v0_1"
    assert (run / "fipwc-FIPWC-v0" / "vecnormalize.pkl").is_file()
    code, out, err = in_process("evaluate", str(run), "--runs", "3", "--no-progress", "threads=1")
    assert code == 0 and "Applying the frozen observation normalisation" in out + err, err


def test_the_zoo_hyperparameter_file_ships_for_the_env():
    import yaml

    from fipwc_cli.interop import zoo_hyperparams

    conf = yaml.safe_load(zoo_hyperparams("td3").read_text())
    assert set(conf) == {"fipwc/FIPWC-v0"} and conf["fipwc/FIPWC-v0"]["policy"] == "MlpPolicy"
    with pytest.raises(FileNotFoundError, match="fipwc ships \\['td3'\\]"):
        zoo_hyperparams("ppo")
