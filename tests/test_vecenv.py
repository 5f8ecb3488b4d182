"""The batched training env: its episodes are fipwc/FIPWC-v0's, bit for bit, and it speaks SB3's VecEnv."""

import numpy as np
import pytest

from fipwc_cli.builders import build_base_law
from fipwc_cli.controllers.action import ActionMap
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.env import FIPWCEnv
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.train.vecenv import FIPWCVecEnv
from fipwc_cli.transition import RewardSpec


def scenario(duration=10.0, F_max=16.0):
    # F_max = 16 N so that a·F_max/F_max·F_max is exact (as in test_batch.py)
    return Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=duration, F_max=F_max),
                    RewardSpec())


def test_vecenv_episodes_equal_the_gym_env_bit_for_bit():
    sc = scenario(duration=3.0)
    N, seed = 3, 77
    v = FIPWCVecEnv(sc, N, seed)
    obs = v.reset()
    envs = [FIPWCEnv(sc.plant, sc.disturbance, sc.uncertainty, sc.sim, sc.reward) for _ in range(N)]
    eo = [e.reset(seed=seed, options={"run": j})[0] for j, e in enumerate(envs)]
    np.testing.assert_array_equal(obs, np.stack(eo))
    acts = np.random.default_rng(0).uniform(-1.2, 1.2, (700, N, 1))  # beyond ±1: both clip
    episodes = [0] * N
    for t in range(700):
        o, r, d, info = v.step(acts[t])
        for j, e in enumerate(envs):
            oe, re_, term, trunc, _ = e.step(acts[t, j])
            assert np.float32(re_) == r[j]
            assert bool(d[j]) == (term or trunc)
            if term or trunc:
                np.testing.assert_array_equal(info[j]["terminal_observation"], oe)
                assert info[j]["TimeLimit.truncated"] == trunc
                assert info[j]["episode"]["l"] == 300
                episodes[j] += 1
                oe, _ = e.reset(seed=seed, options={"run": v.run_of(j, episodes[j])})
            else:
                np.testing.assert_array_equal(e.state, v.x[j])
            np.testing.assert_array_equal(oe, o[j])
    assert episodes == [2, 2, 2]


def test_episode_return_is_the_paper_reward_and_scaling_only_shapes_the_training_reward():
    sc = scenario(duration=0.5)
    a = FIPWCVecEnv(sc, 2, 5)
    b = FIPWCVecEnv(sc, 2, 5, reward_scale=0.01, action_repeat=5)
    a.reset(), b.reset()
    act = np.full((2, 1), 0.3)
    ra = sum(a.step(act)[1] for _ in range(49))
    _, r_last, done_a, info_a = a.step(act)
    rb = 0.0
    for _ in range(10):
        _, r, done_b, info_b = b.step(act)
        rb = rb + r
    assert done_a.all() and done_b.all()
    for j in range(2):
        assert info_a[j]["episode"]["r"] == pytest.approx(info_b[j]["episode"]["r"], rel=1e-12)
        assert info_b[j]["episode"]["l"] == 10  # decisions
        assert rb[j] == pytest.approx(0.01 * info_b[j]["episode"]["r"], rel=1e-5)
    assert ra.shape == (2,) and r_last.dtype == np.float32


def test_residual_action_map_adds_the_base_law():
    sc = scenario(duration=0.2, F_max=20.0)
    pdconf = {"name": "pd", "gains": {"kp_phi": 3.0, "kd_z": -1.0}}
    amap = ActionMap(base=pdconf, scale=10.0)
    u = amap.function(sc.sim, build_base_law(pdconf, sc))
    x = np.array([[0.0, 0.5, 0.1, 0.0, 0.0, 0.0]])
    assert u(x, np.array([0.2]))[0] == pytest.approx(3.0 * 0.1 - 1.0 * 0.5 + 2.0)
    assert ActionMap().function(sc.sim)(x, np.array([0.5]))[0] == 10.0


def test_bad_vecenv_arguments():
    with pytest.raises(ValueError, match="n_envs must be a positive integer"):
        FIPWCVecEnv(scenario(), 0, 1)
    with pytest.raises(ValueError, match="action_repeat"):
        FIPWCVecEnv(scenario(), 2, 1, action_repeat=0)
    with pytest.raises(ValueError, match=r"unknown feature 'angels'.*did you mean 'angles'"):
        FIPWCVecEnv(scenario(), 2, 1, features=["state", "angels"])


def test_mixed_scenarios_alternate_envs_and_match_the_gym_env_without_zdot():
    from fipwc_cli.sim.scenario import variant

    sc = scenario(duration=0.5)
    v = FIPWCVecEnv(sc, 4, 9, variants=("paper", "no_zdot"))
    v.reset()
    act = np.random.default_rng(1).uniform(-1, 1, (50, 4, 1))
    envs = []
    for j in range(4):
        s = variant(sc, "paper" if j % 2 == 0 else "no_zdot")
        e = FIPWCEnv(s.plant, s.disturbance, s.uncertainty, s.sim, s.reward)
        e.reset(seed=9, options={"run": j})
        envs.append(e)
    for t in range(49):
        _, r, _, _ = v.step(act[t])
        for j, e in enumerate(envs):
            _, re_, _, _, info = e.step(act[t, j])
            assert np.float32(re_) == r[j]
            np.testing.assert_array_equal(e.state, v.x[j])
            if j % 2:
                assert info["disturbance"][0] == 0.0  # no ż drift in the no_zdot envs


@pytest.mark.parametrize("F_max", [None, 16.0])
def test_actions_beyond_one_are_applied_as_the_gym_env_applies_them(F_max):
    """With no limit the env applies F = a · 20 N unclipped (a = 3: 60 N); the training VecEnv now does too
    (it clipped a to ±1 before, applying 20 N). With a limit both saturate at F_max."""
    sc = scenario(duration=0.3, F_max=F_max)
    v = FIPWCVecEnv(sc, 2, 1_000_000)
    v.reset()
    envs = [FIPWCEnv(sc.plant, sc.disturbance, sc.uncertainty, sc.sim, sc.reward) for _ in range(2)]
    for j, e in enumerate(envs):
        e.reset(seed=1_000_000, options={"run": j})
    acts = np.array([[3.0], [-2.5]])
    for _ in range(29):
        _, r, _, _ = v.step(acts)
        for j, e in enumerate(envs):
            _, re_, _, _, info = e.step(acts[j])
            assert np.float32(re_) == r[j]
            np.testing.assert_array_equal(e.state, v.x[j])
            assert info["force"] == (acts[j, 0] * 20.0 if F_max is None else np.sign(acts[j, 0]) * F_max)


@pytest.mark.parametrize("F_max", [None, 20.0])
def test_make_vec_equals_the_single_env_bit_for_bit(F_max):
    """gymnasium.make_vec(..., vectorization_mode="vector_entry_point") gives the batched env; sub-env j's e-th
    episode is the single env's run e·N + j, with next-step autoreset, and actions beyond ±1 included."""
    import gymnasium

    import fipwc_cli

    sim = {"F_max": F_max, "duration": 0.2}
    venv = gymnasium.make_vec(fipwc_cli.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", sim=sim)
    obs, _ = venv.reset(seed=5)
    envs = [gymnasium.make(fipwc_cli.ENV_ID, sim=sim).unwrapped for _ in range(3)]
    eo = [e.reset(seed=5, options={"run": j})[0] for j, e in enumerate(envs)]
    np.testing.assert_array_equal(obs, np.stack(eo))
    acts = np.random.default_rng(3).uniform(-2, 2, (45, 3, 1)).astype(np.float32)
    episodes, pending = [0, 0, 0], [False] * 3
    for t in range(45):
        o, r, term, trunc, _ = venv.step(acts[t])
        for j, e in enumerate(envs):
            if pending[j]:  # next-step autoreset: this step only resets sub-env j
                episodes[j] += 1
                oe, _ = e.reset(seed=5, options={"run": 3 * episodes[j] + j})
                assert r[j] == 0.0 and not term[j] and not trunc[j]
                pending[j] = False
            else:
                oe, re_, te, tr, _ = e.step(acts[t, j])
                assert r[j] == re_ and term[j] == te and trunc[j] == tr
                pending[j] = te or tr
            np.testing.assert_array_equal(o[j], oe)
    assert episodes == [2, 2, 2]
    venv.close()


def test_env_takes_config_group_names_and_dicts_with_the_cli_errors():
    import gymnasium

    import fipwc_cli
    from fipwc_cli.errors import ConfigError

    e = gymnasium.make(fipwc_cli.ENV_ID, disturbance="no_zdot", sim={"F_max": None}).unwrapped
    assert e.sim.F_max is None and not e.disturbance.zdot.enabled and e.disturbance.phidot.enabled
    assert gymnasium.make(fipwc_cli.ENV_ID, sim="unbounded").unwrapped.sim.F_max is None
    with pytest.raises(ConfigError, match="disturbance"):
        gymnasium.make(fipwc_cli.ENV_ID, disturbance="windy")
    with pytest.raises(ConfigError, match="dt"):
        gymnasium.make(fipwc_cli.ENV_ID, sim={"dt": -1})
