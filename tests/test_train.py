"""Training pieces, the policy controller, and bad model files."""

from pathlib import Path

import numpy as np
import pytest
import torch

from fipwc_cli.errors import PolicyError
from fipwc_cli.model.params import SimParams
from fipwc_cli.train.features import ScaledObs
from fipwc_cli.train.noise import AnnealedOUActionNoise
from fipwc_cli.train.run import latest_checkpoint, load_info, train
from fipwc_cli.transition import RewardSpec
from fipwc_cli.validate import compose
from tests.helpers import from_model, load_policy

TINY = ["agent.total_timesteps=320", "agent.learning_starts=100", "agent.actor_layers=[8]",
        "agent.critic_layers=[8]", "agent.batch_size=32", "train.eval_freq=160", "train.eval_runs=4",
        "train.checkpoint_freq=160", "sim.duration=1.0", "train.progress=false", "train.tensorboard=false",
        "train.n_envs=4"]


def test_annealed_ou_noise_decays_linearly_and_is_seeded():
    n = AnnealedOUActionNoise(1, sigma=0.3, sigma_min=0.05, anneal_steps=100, seed=1)
    assert n.current_sigma() == pytest.approx(0.3)
    for _ in range(50):
        n()
    assert n.current_sigma() == pytest.approx(0.175)
    for _ in range(100):
        n()
    assert n.current_sigma() == pytest.approx(0.05)
    a = AnnealedOUActionNoise(1, 0.3, 0.0, 10, seed=7)
    b = AnnealedOUActionNoise(1, 0.3, 0.0, 10, seed=7)
    np.testing.assert_array_equal([a() for _ in range(5)], [b() for _ in range(5)])


def test_annealed_ou_noise_variance_follows_the_ou_recursion():
    # with sigma constant, the stationary variance of n_{k+1} = n_k(1-θdt) + σ√dt ξ is σ²dt / (1-(1-θdt)²)
    n = AnnealedOUActionNoise(1, sigma=0.3, sigma_min=0.3, anneal_steps=1, theta=5.0, dt=0.01, seed=0)
    xs = np.array([n()[0] for _ in range(60000)])[2000:]
    a = 1 - 5.0 * 0.01
    assert xs.var() == pytest.approx(0.09 * 0.01 / (1 - a * a), rel=0.08)


def test_scaled_obs_divides_and_clamps():
    import gymnasium as gym

    f = ScaledObs(gym.spaces.Box(-1e9, 1e9, (6,), np.float32), scale=[1, 2, 0.5, 1, 1, 1], clip=3.0)
    out = f(torch.tensor([[1.0, 2.0, 0.25, 100.0, -100.0, 0.5]]))
    np.testing.assert_allclose(out.numpy(), [[1.0, 1.0, 0.5, 3.0, -3.0, 0.5]])


def test_training_aids_terminate_early_and_clip():
    import gymnasium as gym

    from fipwc_cli.env import FIPWCEnv
    from fipwc_cli.train.wrappers import TrainingAids

    env = TrainingAids(FIPWCEnv(sim=SimParams(duration=5.0)), reward_clip=0.5, terminate_angle_deg=1.0,
                       terminate_penalty=-7.0)
    env.reset(seed=0)
    ended = False
    for _ in range(500):
        _, r, term, _, info = env.step(np.array([1.0], np.float32))  # full push: the pendulum tips
        assert r >= -7.0
        if term:
            ended = True
            assert r == -7.0 and info["early_termination"]
            break
    assert ended
    assert isinstance(env, gym.Wrapper)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("train")
    cfg = compose([*TINY, f"train.out_dir={d}"])
    return train(cfg), cfg


def test_train_writes_model_logs_curve_and_config(tiny_run):
    d, _ = tiny_run
    for f in ("model.zip", "best_model.zip", "config.yaml", "evaluations.csv", "progress.csv",
              "learning_curve.png", "train_info.json"):
        assert (d / f).stat().st_size > 0, f
    assert latest_checkpoint(d)[1] == 320
    ev = (d / "evaluations.csv").read_text().splitlines()
    assert ev[0] == "timesteps,mean,median,std,diverged,mean_paper,mean_no_zdot,median_paper,median_no_zdot"
    assert [r.split(",")[0] for r in ev[1:]] == ["160", "320"]
    assert load_info(d)["steps_per_second"] > 0


def test_same_seed_same_model(tiny_run, tmp_path):
    from stable_baselines3 import DDPG

    d1, _ = tiny_run
    d2 = train(compose([*TINY, f"train.out_dir={tmp_path}"]))
    p1 = DDPG.load(d1 / "model.zip").policy.state_dict()
    p2 = DDPG.load(d2 / "model.zip").policy.state_dict()
    assert p1.keys() == p2.keys()
    for k in p1:
        assert torch.equal(p1[k], p2[k]), k
    d3 = train(compose([*TINY, f"train.out_dir={tmp_path / 'other'}", "seed=1"]))
    p3 = DDPG.load(d3 / "model.zip").policy.state_dict()
    assert not all(torch.equal(p1[k], p3[k]) for k in p1)


def test_resume_continues_from_the_last_checkpoint(tmp_path, caplog):
    """--resume appends to the logs, and its progress counts the run's decisions."""
    import logging

    import pandas as pd

    half = [*TINY[1:], "agent.total_timesteps=160", f"train.out_dir={tmp_path}"]
    d = train(compose(half))
    assert latest_checkpoint(d)[1] == 160
    episodes = len(pd.read_csv(d / "monitor-0.csv", skiprows=1))
    first = pd.read_csv(d / "progress.csv")
    caplog.set_level(logging.INFO, logger="fipwc")
    d = train(compose([*TINY, f"train.out_dir={tmp_path}", "train.resume=true", "train.progress=true"]))
    info = load_info(d)
    assert info["resumed_from"] == 160 and latest_checkpoint(d)[1] == 320
    assert len(pd.read_csv(d / "monitor-0.csv", skiprows=1)) > episodes  # appended, not truncated
    both = pd.read_csv(d / "progress.csv")
    assert list(both.columns)[:len(first.columns)] == list(first.columns)
    assert both["time/total_timesteps"].iloc[:len(first)].tolist() == first["time/total_timesteps"].tolist()
    assert both["time/total_timesteps"].max() == 320
    lines = [r.getMessage() for r in caplog.records]
    assert "Resuming ddpg-seed0 from 160 of 320 decisions (logs are appended to)." in lines
    assert "training: 320/320 decisions (100%)" in lines  # the whole run, not the 160 remaining
    assert not any("/160 decisions" in m for m in lines)


LEGACY = ["agent.features=[raw]", "agent.residual.base=null", "train.n_envs=1"]


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
@pytest.mark.parametrize("setup", ["features+residual", "legacy raw"])
def test_policy_controller_equals_model_predict(tmp_path, algo, setup):
    """The batch controller computes the same inputs and actions as SB3's own predict, and applies
    the model's recorded action map (PD + 10 N·a for the default preset, a·F_max for raw models)."""
    from stable_baselines3 import DDPG, SAC, TD3

    from fipwc_cli.controllers.linear import PDGains, pd
    from fipwc_cli.train.run import make_vec_env
    from fipwc_cli.train.sb3_model import make_model

    extra = LEGACY if setup == "legacy raw" else []
    cfg = compose([*TINY, f"agent={algo}", f"train.out_dir={tmp_path}", *extra])
    model = make_model(cfg, make_vec_env(cfg, tmp_path), None)
    model.save(tmp_path / "m.zip")
    loaded = {"ddpg": DDPG, "td3": TD3, "sac": SAC}[algo].load(tmp_path / "m.zip")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, 6)) * np.array([1, 1, 0.3, 3, 0.3, 3])
    ctrl = load_policy(str(tmp_path / "m.zip"), SimParams(), RewardSpec())
    ctrl.reset(64)
    ctrl(x * 0.5)  # one step of history, so delta and last_action are not trivial
    obs = ctrl.inputs(x)
    assert obs.shape == (64, 6 if extra else 18)
    expected, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_allclose(ctrl.actions(obs), expected[:, 0], rtol=1e-6, atol=1e-7)
    base = 0.0 if extra else pd(PDGains(**dict(cfg.controller.gains)))(x)
    scale = 20.0 if extra else 10.0
    np.testing.assert_allclose(ctrl(x), base + expected[:, 0].astype(np.float64) * scale, rtol=1e-6, atol=1e-5)
    in_mem = from_model(loaded, SimParams(), RewardSpec())
    np.testing.assert_array_equal(in_mem.actions(obs), ctrl.actions(obs))


def test_bad_model_files_fail_with_one_line(tmp_path, tiny_run):
    d, _ = tiny_run
    S, R = SimParams(), RewardSpec()
    cases = {}
    cases["missing"] = (str(tmp_path / "nope.zip"), "not found")
    (tmp_path / "empty.zip").write_bytes(b"")
    cases["empty"] = (str(tmp_path / "empty.zip"), "not a readable stable-baselines3 model")
    data = (d / "model.zip").read_bytes()
    (tmp_path / "trunc.zip").write_bytes(data[: len(data) // 2])
    cases["truncated"] = (str(tmp_path / "trunc.zip"), "not a readable stable-baselines3 model")
    (tmp_path / "text.zip").write_text("hello")
    cases["wrong kind (text)"] = (str(tmp_path / "text.zip"), "not a readable stable-baselines3 model")
    cases["no policy"] = (None, "needs a model file")
    cases["shipped unknown"] = ("shipped:nonexistent", "no shipped policy 'nonexistent'")
    for name, (path, fragment) in cases.items():
        with pytest.raises(PolicyError) as e:
            load_policy(path, S, R)
        assert fragment in str(e.value), name
        assert "\n" not in str(e.value), name


def test_wrong_algorithm_and_wrong_observation_space(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO, TD3

    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16).save(tmp_path / "ppo.zip")
    with pytest.raises(PolicyError, match="fipwc evaluates DDPG, TD3 or SAC"):
        load_policy(str(tmp_path / "ppo.zip"), SimParams(), RewardSpec())
    TD3("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [8]}).save(tmp_path / "pend.zip")
    with pytest.raises(PolicyError, match=r"expects inputs of shape \(3,\)"):
        load_policy(str(tmp_path / "pend.zip"), SimParams(), RewardSpec())


def test_the_shipped_policy_loads_and_matches_its_own_predict():
    from fipwc_cli.controllers.policy import load_sb3_model

    model, path = load_sb3_model("shipped:ddpg")
    assert path.name == "model.zip" and path.stat().st_size < 3 * 2**20
    ctrl = load_policy("shipped:ddpg", SimParams(), RewardSpec())
    assert ctrl.features == ("state", "angles", "delta", "last_action", "time")
    rng = np.random.default_rng(3)
    ctrl.reset(32)
    ctrl(rng.normal(size=(32, 6)))
    obs = ctrl.inputs(rng.normal(size=(32, 6)))
    np.testing.assert_allclose(ctrl.actions(obs), model.predict(obs, deterministic=True)[0][:, 0], atol=1e-6)


def test_policy_actions_do_not_depend_on_the_batch():
    ctrl = load_policy("shipped:ddpg", SimParams(), RewardSpec())
    obs = np.random.default_rng(5).normal(size=(2500, 18)).astype(np.float32)
    full = ctrl.actions(obs)
    for start, size in ((0, 1), (3, 1), (7, 993), (100, 2400)):
        np.testing.assert_array_equal(ctrl.actions(obs[start:start + size]), full[start:start + size])


def test_policy_study_does_not_depend_on_chunking():
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.model.params import PlantParams
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.sim.scenario import Scenario

    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=0.5), RewardSpec())
    ctrl = load_policy("shipped:ddpg", SimParams(), RewardSpec())
    whole = rollout(ctrl, sc, 0, np.arange(12)).reward
    parts = np.concatenate([rollout(ctrl, sc, 0, np.arange(a, b)).reward for a, b in ((0, 1), (1, 5), (5, 12))])
    np.testing.assert_array_equal(whole, parts)


def _copy_of(tiny_run, tmp_path):
    """The module's trained run, copied to ``tmp_path``: the run that `train` with ``TINY`` there would have made."""
    import shutil

    d, _ = tiny_run
    return Path(shutil.copytree(d, tmp_path / d.name))


def test_an_existing_run_is_never_replaced_without_asking(tmp_path, tiny_run):
    from fipwc_cli.errors import ConfigError

    d = _copy_of(tiny_run, tmp_path)
    before = (d / "model.zip").read_bytes()
    with pytest.raises(ConfigError, match="exists: use --resume to continue it or --overwrite to replace it"):
        train(compose([*TINY, f"train.out_dir={tmp_path}"]))
    assert (d / "model.zip").read_bytes() == before
    train(compose([*TINY, f"train.out_dir={tmp_path}", "train.overwrite=true", "seed=0"]))
    assert (d / "model.zip").exists()


def test_a_missing_device_fails_before_the_run_folder_is_touched(tmp_path, tiny_run):
    from fipwc_cli.errors import ConfigError

    d = _copy_of(tiny_run, tmp_path)
    files = sorted(p.name for p in d.iterdir())
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(ConfigError, match="no CUDA device"):
        train(compose([*TINY, f"train.out_dir={tmp_path}", "train.device=cuda", "train.overwrite=true"]))
    assert sorted(p.name for p in d.iterdir()) == files


def test_learning_curve_orders_the_episodes_of_resumed_sessions():
    """Each session's monitor clock restarts at 0 in the appended log; the curve keeps the sessions in order."""
    import pandas as pd

    from fipwc_cli.report.figures import _session_times

    m = _session_times(pd.DataFrame({"r": [1, 2, 3, 4, 5], "l": 1, "t": [1.0, 2.0, 0.5, 1.5, 0.2]}))
    assert m["t"].tolist() == [1.0, 2.0, 2.5, 3.5, 3.7]


def test_evaluation_rows_give_each_scenarios_median_and_keep_an_older_header(tmp_path):
    """The pooled rewards are split per scenario in ``score``'s order; a file begun before the per-scenario
    medians keeps its columns, so a resumed run's CSV stays rectangular."""
    import numpy as np
    import pandas as pd

    from fipwc_cli.train.evaluation import append_evaluation

    r = np.array([-1.0, -2.0, -9.0, -10.0, -20.0, -300.0])
    csv = tmp_path / "evaluations.csv"
    assert append_evaluation(csv, 5, r, np.zeros(6, bool), {"paper": -4.0, "no_zdot": -110.0}) == (r.mean(), -9.5)
    row = pd.read_csv(csv).iloc[0]
    assert (row["median_paper"], row["median_no_zdot"]) == (-2.0, -20.0)
    old = tmp_path / "old.csv"
    old.write_text("timesteps,mean,median,std,diverged,mean_paper,mean_no_zdot\n")
    append_evaluation(old, 7, r, np.zeros(6, bool), {"paper": -4.0, "no_zdot": -110.0})
    ev = pd.read_csv(old)
    assert list(ev.columns)[-1] == "mean_no_zdot" and ev.iloc[0]["timesteps"] == 7


def test_annealed_gaussian_noise_decays_linearly_and_plain_gaussian_does_not():
    """agent.noise.kind=annealed_gaussian: ε goes from σ to σ_min over its share of the steps, the samples'
    spread with it; kind=gaussian keeps σ (the shipped ddpg preset's sigma_min is not used by it)."""
    import numpy as np

    from fipwc_cli.train.noise import GaussianActionNoise

    n = GaussianActionNoise(1, 0.3, seed=2, sigma_min=0.03, anneal_steps=1000)
    early = np.array([n() for _ in range(200)])
    assert n.current_sigma() == pytest.approx(0.3 - 0.27 * 0.2)
    for _ in range(800):
        n()
    late = np.array([n() for _ in range(200)])
    assert n.current_sigma() == 0.03
    assert 0.25 < early.std() < 0.33 and 0.025 < late.std() < 0.035
    plain = GaussianActionNoise(1, 0.3, seed=2)
    for _ in range(2000):
        plain()
    assert plain.current_sigma() == 0.3
    # and the preset builds it: each env's noise anneals over its own share of the transitions
    from fipwc_cli.train.sb3_model import action_noise
    from fipwc_cli.validate import compose

    a = compose(["agent=ddpg_fast"]).agent
    vec = action_noise(a, 0, 64)
    assert vec.noises[0].anneal_steps == int(a.total_timesteps) // 64 and vec.noises[5].sigma_min == 0.03


def test_log_compressed_training_cost_keeps_small_costs_and_compresses_large_ones():
    """agent.aids.reward_log = c0: a decision's cost c is trained on as c0·log(1 + c/c0); the order of any two
    costs is kept (it is monotone), a quiet decision's cost barely changes and a fall's is compressed."""
    import numpy as np

    from fipwc_cli.train.aids import shape_reward

    rew = -np.array([0.0, 0.005, 2.5, 1e3, 1e7])
    got = shape_reward(rew, np.zeros(5), reward_log=0.03)
    np.testing.assert_allclose(got, -0.03 * np.log1p(-rew / 0.03))
    assert got[0] == 0.0 and np.all(np.diff(got) < 0)
    assert got[1] == pytest.approx(rew[1], rel=0.1) and got[4] > -1.0
    # the action penalty and the scale apply after the compression; without it nothing changes
    np.testing.assert_allclose(shape_reward(rew, np.full(5, 0.5), 2.0, None, 0.1, 0.03), 2.0 * got - 0.025)
    np.testing.assert_array_equal(shape_reward(rew, np.zeros(5)), rew)


def test_reward_log_is_checked():
    from fipwc_cli.errors import ConfigError
    from fipwc_cli.train.checks import check_train_config
    from fipwc_cli.validate import compose

    for bad, why in ((["agent.aids.reward_log=-1"], "must be a positive cost"),
                     (["train.n_envs=1", "agent.scenarios=[paper]", "agent.features=[raw]", "agent.residual.base=null",
                      "agent.aids.action_penalty=0"], "reward_log needs the batched env")):
        with pytest.raises(ConfigError, match=why):
            check_train_config(compose(["agent=ddpg_fast", *bad]))


@pytest.mark.parametrize("bad, why", [
    (["agent.algo=ppo"], "unknown agent algorithm 'ppo'"),
    (["agent.noise.kind=pink"], "agent.noise.kind must be one of"),
    (["agent.gamma=1.5"], r"agent.gamma must be in \(0, 1\]"),
    (["agent.critic_layers=[]"], "agent.critic_layers must be a non-empty list"),
    (["agent.noise.sigma=-1"], "agent.noise.sigma must be a non-negative number"),
    (["agent.features=[state]", "agent.aids.obs_scale=[1,1,1,1,1,1]"], "obs_scale applies to raw observations"),
    (["agent.scenarios=[paper,paper]"], "agent.scenarios must list each of"),
    (["agent.residual.scale=0"], "agent.residual.scale must be a positive number"),
    (["train.eval_runs=0"], "train.eval_runs must be a positive integer"),
    (["+agent.extra.bogus=1"], r"agent.extra has key\(s\) \['bogus'\] that DDPG does not accept"),
    (["agent=es", "+agent.es.bogus=1"], r"unknown key\(s\) \['bogus'\] in agent.es"),
    # several topics wrong at once: the first topic's message (the choices before the train node)
    (["agent.activation=sigmoid", "train.n_envs=0"], "agent.activation must be one of"),
])
def test_train_config_checks_each_topic(bad, why):
    from fipwc_cli.errors import ConfigError
    from fipwc_cli.train.checks import check_train_config

    with pytest.raises(ConfigError, match=why):
        check_train_config(compose(["agent=ddpg", *bad]))
    check_train_config(compose(["agent=ddpg"]))
