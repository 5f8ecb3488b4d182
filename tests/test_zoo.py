"""Models trained elsewhere: rl-zoo3's run layout, its frozen VecNormalize statistics,
and ``controller.precision=float32``, which reproduces SB3's own ``model.predict`` rollouts run for run.

The zoo run folder is built with SB3 itself, laid out as rl-zoo3 lays it out (rl-zoo3 is not a dependency)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import yaml

import fipwc_cli  # noqa: F401  (registers fipwc/FIPWC-v0)
from fipwc_cli.controllers.policy import load_policy_controller, policy_label
from fipwc_cli.errors import PolicyError

SEED, RUNS = 3, [0, 1, 2]


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory):
    """``logs/td3/fipwc-FIPWC-v0_1/``: the final model, best_model.zip, and ``fipwc-FIPWC-v0/`` with config.yml
    (``normalize: true``) and vecnormalize.pkl, from a TD3 that took a few hundred updates behind VecNormalize."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    run = tmp_path_factory.mktemp("zoo") / "logs" / "td3" / "fipwc-FIPWC-v0_1"
    params = run / "fipwc-FIPWC-v0"
    params.mkdir(parents=True)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("fipwc/FIPWC-v0")]), norm_obs=True, norm_reward=True)
    model = TD3("MlpPolicy", venv, seed=0, learning_starts=200, policy_kwargs={"net_arch": [32, 32]})
    model.learn(600)
    model.save(run / "fipwc-FIPWC-v0.zip")
    model.save(run / "best_model.zip")
    venv.save(params / "vecnormalize.pkl")
    # rl-zoo3 writes its hyperparameters as an OrderedDict dumped to a list of [key, value] pairs
    (params / "config.yml").write_text(yaml.dump([["normalize", True], ["policy", "MlpPolicy"]]))
    (params / "args.yml").write_text(yaml.dump([["algo", "td3"], ["env", "fipwc/FIPWC-v0"]]))
    return run, model, venv


def sb3_rollouts(model, norm) -> np.ndarray:
    """Each run's return as rl-zoo3's `enjoy` scores it: the env, the frozen statistics, ``model.predict``."""
    out = []
    for i in RUNS:
        env = gym.make("fipwc/FIPWC-v0")
        obs, _ = env.reset(seed=SEED, options={"run": i})
        total, done = 0.0, False
        while not done:
            a, _ = model.predict(norm(obs[None])[0] if norm else obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(a)
            total, done = total + r, term or trunc
        out.append(total)
    return np.array(out)


def fipwc_rollouts(path, **kw) -> np.ndarray:
    from fipwc_cli.sim.batch import rollout

    sc = gym.make("fipwc/FIPWC-v0").unwrapped.scenario  # the env's own scenario: the paper's
    ctrl = load_policy_controller(str(path), sc.sim, sc.reward, **kw)
    return rollout(ctrl, sc, SEED, np.array(RUNS)).reward


def test_a_zoo_run_folder_is_recognised_and_labelled_from_its_folder(zoo_run):
    run, _, _ = zoo_run
    from fipwc_cli.controllers.policy import resolve_path

    assert resolve_path(str(run)) == run / "fipwc-FIPWC-v0.zip"  # the final model, as `enjoy` loads it
    assert policy_label(str(run)) == policy_label(str(run / "best_model.zip")) == "zoo-td3-1"
    assert policy_label(str(run.parent / "x" / "model.zip")) == "model"  # not a zoo run: the file's stem


def test_float32_reproduces_sb3s_own_rollouts_run_for_run_with_the_frozen_normalisation(zoo_run):
    run, model, venv = zoo_run
    venv.training = False
    want = sb3_rollouts(model, venv.normalize_obs)
    got = fipwc_rollouts(run, precision="float32")
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # float64 (the default) applies the same statistics: the same policy, so the same mean to a few percent
    f64 = fipwc_rollouts(run)
    assert f64.mean() == pytest.approx(want.mean(), rel=0.05)
    # and the statistics matter: the raw observation gives another policy (what fipwc did before)
    raw = sb3_rollouts(model, None)
    assert not np.allclose(raw, want, rtol=1e-3)


def test_float32_reproduces_a_plain_model_too(zoo_run, tmp_path):
    _, model, _ = zoo_run
    model.save(tmp_path / "plain.zip")
    np.testing.assert_allclose(fipwc_rollouts(tmp_path / "plain.zip", precision="float32"),
                               sb3_rollouts(model, None), rtol=1e-9)


def reload(stats):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    return VecNormalize.load(str(stats), DummyVecEnv([lambda: gym.make("fipwc/FIPWC-v0")]))


def test_statistics_that_cannot_apply_are_refused(zoo_run, tmp_path):
    import shutil

    run, _, _ = zoo_run
    bad = tmp_path / "fipwc-FIPWC-v0_2"
    shutil.copytree(run, bad)
    stats = bad / "fipwc-FIPWC-v0" / "vecnormalize.pkl"
    v = reload(stats)
    v.obs_rms.mean, v.obs_rms.var = np.zeros(4), np.ones(4)
    v.save(stats)
    with pytest.raises(PolicyError, match=r"statistics of shape \(4,\), but the model observes \(6,\)"):
        fipwc_rollouts(bad)
    stats.write_bytes(b"not a pickle")
    with pytest.raises(PolicyError, match="is not a readable VecNormalize file"):
        fipwc_rollouts(bad)
    stats.unlink()
    with pytest.raises(PolicyError, match=r"was trained with normalize: true .* but no vecnormalize\.pkl"):
        fipwc_rollouts(bad)
    with pytest.raises(PolicyError, match=r"controller.precision='float16' is not one of \['float64', 'float32'\]"):
        fipwc_rollouts(run, precision="float16")


def test_the_statistics_are_part_of_the_studys_identity(zoo_run, tmp_path):
    import shutil

    from fipwc_cli.montecarlo import identity
    from fipwc_cli.validate import compose

    run, _, _ = zoo_run
    other = tmp_path / "td3" / "fipwc-FIPWC-v0_1"
    shutil.copytree(run, other)

    def ident(p, *ovs):
        return identity(compose(["controller=policy", f"controller.path='{p}'", *ovs]))

    a = ident(run)
    assert a["controller"]["normalization_sha256"] and "precision" not in a["controller"]
    stats = other / "fipwc-FIPWC-v0" / "vecnormalize.pkl"
    v = reload(stats)
    v.obs_rms.mean = v.obs_rms.mean + 1.0
    v.save(stats)
    b = ident(other)
    assert a["controller"]["sha256"] == b["controller"]["sha256"]  # the same model file
    assert a["controller"]["normalization_sha256"] != b["controller"]["normalization_sha256"]
    assert ident(run, "controller.precision=float32")["controller"]["precision"] == "float32"


def test_fipwc_evaluate_on_a_zoo_run_says_it_normalises_and_refuses_what_it_cannot_apply(zoo_run, in_process,
                                                                                         tmp_path):
    """The user's path: `fipwc evaluate <zoo run>` names the statistics in one line and labels the study
    zoo-td3-1; a statistics file of another model, or an unknown precision, is one line, exit 2, nothing written.
    In-process (tests/conftest.in_process): evaluate's rules, not process behaviour."""
    import shutil

    run, _, _ = zoo_run
    code, out, err = in_process("evaluate", str(run), "--runs", "4", "--out", "out")
    assert code == 0, err
    assert "Applying the frozen observation normalisation in" in out
    (study,) = (tmp_path / "out" / "studies").iterdir()
    assert study.name.startswith("zoo-td3-1-paper-")

    bad = tmp_path / "td3" / "fipwc-FIPWC-v0_7"
    shutil.copytree(run, bad)
    v = reload(bad / "fipwc-FIPWC-v0" / "vecnormalize.pkl")
    v.obs_rms.mean, v.obs_rms.var = np.zeros(3), np.ones(3)
    v.save(bad / "fipwc-FIPWC-v0" / "vecnormalize.pkl")
    for args, why in (([str(bad)], "holds statistics of shape (3,), but the model observes (6,)"),
                      ([str(run), "controller.precision=float16"], "controller.precision='float16' is not one of")):
        code, out, err = in_process("evaluate", *args, "--runs", "4", "--out", "bad")
        assert code == 2, out + err
        (line,) = [ln for ln in err.splitlines() if ln.strip()]
        assert why in line
        assert not (tmp_path / "bad" / "studies").exists() or not any((tmp_path / "bad" / "studies").iterdir())


def test_the_frozen_statistics_clip_as_vecnormalize_does(zoo_run):
    """Observations far outside the statistics are clipped at ±clip_obs, bit for bit as VecNormalize does."""
    from fipwc_cli.controllers import zoo

    run, _, venv = zoo_run
    venv.training = False
    norm = zoo.load_stats(run / "fipwc-FIPWC-v0" / "vecnormalize.pkl", (6,))
    obs = np.random.default_rng(0).normal(size=(50, 6)) * np.array([1, 10, 1e3, 1e4, 1e5, 1e6])
    got, want = norm(obs), venv.normalize_obs(obs).astype(np.float32)
    np.testing.assert_array_equal(got, want)
    assert np.isin(np.abs(got), np.float32(venv.clip_obs)).any()  # the clip was reached, so it was tested
    assert np.abs(got).max() <= venv.clip_obs


def test_float32_actions_equal_model_predict_bit_for_bit(tmp_path):
    """The float32 mode's actions are ``model.predict``'s, bit for bit, SB3's rescaling from [−1, 1] to the action
    space included (``low + ½(a + 1)(high − low)``, which is not the identity in float32). An untrained TD3 acts
    on both sides of 0 (the trained fixture's actions sit near −1, where the rescale happens to be exact)."""
    from stable_baselines3 import TD3

    TD3("MlpPolicy", gym.make("fipwc/FIPWC-v0"), seed=0, policy_kwargs={"net_arch": [32, 32]}).save(tmp_path / "m.zip")
    model = TD3.load(tmp_path / "m.zip")
    sc = gym.make("fipwc/FIPWC-v0").unwrapped.scenario
    ctrl = load_policy_controller(str(tmp_path / "m.zip"), sc.sim, sc.reward, precision="float32")
    x = np.random.default_rng(1).normal(size=(300, 6)) * np.array([0.5, 0.5, 0.3, 1.0, 0.3, 1.0])
    inputs = ctrl.inputs(np.r_[x, 10 * x])
    want = np.array([model.predict(o, deterministic=True)[0][0] for o in inputs], dtype=np.float64)
    np.testing.assert_array_equal(ctrl.actions(inputs), np.clip(want, -1.0, 1.0))
    # The rescale matters in float32: somewhere the raw actor output differs from predict's in the last bits
    # (a positive a: a + 1 rounds), so dropping the rescale fails the comparison above.
    import torch

    with torch.inference_mode():
        raw = np.array([ctrl.actor(torch.from_numpy(o[None]))[0, 0].item() for o in inputs])
    assert (raw > 0).any() and (raw < 0).any() and (np.float32(raw) != np.float32(want)).any()
