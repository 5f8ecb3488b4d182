"""Tests for fipwc_cli.env (the Gymnasium env) and fipwc_cli.frame (its rgb_array frames)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fipwc_cli
from fipwc_cli.disturbances import OUChannel, OUDisturbance, Uncertainty, draw_runs
from fipwc_cli.env import FIPWCEnv
from fipwc_cli.frame import geometry
from fipwc_cli.kernel import transition
from fipwc_cli.model.dynamics import mass_matrix
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.transition import RewardSpec

ZERO = np.zeros(1, dtype=np.float32)
WEIGHTS = np.array([0.1, 0.5, 1.0, 1.0, 1.2, 1.0])


def make(**kw) -> gym.Env:
    return gym.make(fipwc_cli.ENV_ID, **kw)


def rollout(env: gym.Env, seed: int, steps: int, action=ZERO, options=None):
    _, info = env.reset(seed=seed, options=options)
    states, rewards, infos = [env.unwrapped.state], [], [info]
    for _ in range(steps):
        _, r, term, trunc, info = env.step(action)
        states.append(env.unwrapped.state)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return np.array(states), np.array(rewards), infos


# ---------------------------------------------------------------- registration and checkers

def test_registered_and_makes():
    assert fipwc_cli.ENV_ID == "fipwc/FIPWC-v0"
    env = make()
    assert isinstance(env.unwrapped, FIPWCEnv)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space.shape == (6,) and env.observation_space.dtype == np.float32
    env.close()


def test_gymnasium_env_checker_passes_without_warnings():
    env = make().unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


def test_sb3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make().unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []


def test_passive_checker_on_made_env_is_quiet():
    """gym.make wraps the env in PassiveEnvChecker; a normal episode start must not warn."""
    env = make()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env.reset(seed=0)
        for _ in range(5):
            env.step(env.action_space.sample())
    assert [str(w.message) for w in caught] == []


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        FIPWCEnv().step(ZERO)


def test_non_finite_action_raises():
    env = make().unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], dtype=np.float32))


# ---------------------------------------------------------------- episode structure

def test_truncates_at_1000_steps_with_zero_action():
    env = make()
    env.reset(seed=3)
    for k in range(1, 1001):
        obs, r, term, trunc, _ = env.step(ZERO)
        assert not term
        assert trunc == (k == 1000), k
        assert env.observation_space.contains(obs)
        assert np.isfinite(r) and r <= 0
    assert env.unwrapped.sim.steps == 1000


def test_duration_sets_episode_length():
    env = make(sim=SimParams(duration=0.5))
    _, rewards, _ = rollout(env, 0, 10_000)
    assert len(rewards) == 50


def test_start_state_is_upright_rest():
    env = make()
    obs, info = env.reset(seed=5)
    np.testing.assert_array_equal(obs, np.zeros(6, dtype=np.float32))
    np.testing.assert_array_equal(env.unwrapped.state, np.zeros(6))
    assert set(info["params"]) == set(UNCERTAIN)


def test_info_contents():
    env = make()
    _, info0 = env.reset(seed=1)
    _, _, _, _, info = env.step(np.array([0.25], dtype=np.float32))
    assert set(info) >= {"params", "disturbance", "force", "saturated"}
    assert info["params"] == info0["params"]
    assert info["disturbance"].shape == (3,) and np.all(np.isfinite(info["disturbance"]))
    assert info["force"] == pytest.approx(0.25 * 20.0)
    assert info["saturated"] is False
    _, _, _, _, info = env.step(np.array([-3.0], dtype=np.float32))
    assert info["force"] == -20.0 and info["saturated"] is True


def test_params_in_info_are_the_plant_stepped():
    env = make()
    _, info = env.reset(seed=8)
    p = env.unwrapped.params
    assert info["params"] == {n: float(getattr(p, n)) for n in UNCERTAIN}


# ---------------------------------------------------------------- reproducibility and common random numbers

def test_same_seed_same_trajectory():
    env_a, env_b = make(), make()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (200, 1)).astype(np.float32)
    for env in (env_a, env_b):
        env.reset(seed=123)
    for a in actions:
        oa = env_a.step(a)
        ob = env_b.step(a)
        np.testing.assert_array_equal(oa[0], ob[0])
        assert oa[1] == ob[1]
        np.testing.assert_array_equal(env_a.unwrapped.state, env_b.unwrapped.state)
    # a reset with the same seed on a used env replays it too
    s1, r1, _ = rollout(env_a, 7, 100)
    s2, r2, _ = rollout(env_a, 7, 100)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(r1, r2)


def test_different_seed_different_params_and_trajectory():
    env = make()
    _, i1 = env.reset(seed=1)
    _, i2 = env.reset(seed=2)
    assert all(i1["params"][n] != i2["params"][n] for n in UNCERTAIN)
    s1, _, _ = rollout(env, 1, 50)
    s2, _, _ = rollout(env, 2, 50)
    assert not np.allclose(s1[1:], s2[1:])


def test_unseeded_resets_draw_new_plants():
    env = make()
    env.reset(seed=0)
    _, a = env.reset()
    _, b = env.reset()
    assert a["params"] != b["params"]


@pytest.mark.parametrize(("seed", "run"), [(0, 0), (2024, 17)])
def test_run_option_replays_the_mc_run(seed, run):
    """reset(seed=s, options={"run": i}) meets the plant and gusts of run i of an MC study with seed s."""
    steps = 1000
    pxi, oxi = draw_runs(seed, [run], steps)
    p = Uncertainty().apply(PlantParams(), pxi[0])
    y = OUDisturbance().paths(oxi, 0.01)[0]

    env = make()
    states, rewards, infos = rollout(env, seed, steps, options={"run": run})
    for n in UNCERTAIN:
        assert getattr(env.unwrapped.params, n) == getattr(p, n)
        assert infos[0]["params"][n] == getattr(p, n)
    assert len(rewards) == steps
    np.testing.assert_array_equal(np.array([info["disturbance"] for info in infos[1:]]), y)

    # and the same transitions the batch engine would take
    spec, x = RewardSpec(), np.zeros((1, 6))
    pb = Uncertainty().apply(PlantParams(), pxi)
    for k in range(steps):
        x, r, div = transition(x, 0.0, pb, y[k][None], 0.01, spec)
        np.testing.assert_allclose(states[k + 1], x[0], rtol=1e-12, atol=1e-12)
        assert rewards[k] == pytest.approx(float(r[0]), rel=1e-10, abs=1e-15)
        assert not div[0]


def test_run_option_needs_a_seed():
    with pytest.raises(ValueError, match="seed"):
        make().reset(options={"run": 3})


def test_run_option_uses_the_uncertainty_config():
    env = make(uncertainty=Uncertainty(enabled=False))
    env.reset(seed=1, options={"run": 4})
    for n in UNCERTAIN:
        assert getattr(env.unwrapped.params, n) == getattr(PlantParams(), n)


# ---------------------------------------------------------------- reward and divergence

def test_reward_is_quadratic_cost_on_returned_state():
    env = make()
    env.reset(seed=9)
    rng = np.random.default_rng(1)
    for _ in range(300):
        a = rng.uniform(-1.2, 1.2, 1).astype(np.float32)
        _, r, term, _, info = env.step(a)
        x = env.unwrapped.state
        F = info["force"]
        assert F == pytest.approx(float(np.clip(a[0], -1, 1)) * 20.0)
        assert r == pytest.approx(-0.01 * (WEIGHTS @ x**2 + 0.1 * F**2), rel=1e-12, abs=1e-300)
        assert not term


def test_reward_on_float32_observation_is_close():
    env = make()
    env.reset(seed=10)
    obs, r, *_ = env.step(np.array([0.5], dtype=np.float32))
    assert r == pytest.approx(-0.01 * (WEIGHTS @ obs.astype(float) ** 2 + 0.1 * 10.0**2), rel=1e-6)


def test_divergence_on_absurd_time_step():
    """dt = 0.5 s puts the stiff cart mode (−66 s⁻¹) far outside RK4's stability region: the first
    step's state passes 1e9, which scores −1e7 and terminates (the paper's rule)."""
    env = make(sim=SimParams(dt=0.5, duration=100.0), uncertainty=Uncertainty(enabled=False))
    env.reset(seed=0)
    obs, r, term, trunc, _ = env.step(np.ones(1, dtype=np.float32))
    assert np.max(np.abs(env.unwrapped.state)) > 1e9
    assert r == -1e7
    assert term is True and trunc is False
    assert env.observation_space.contains(obs)  # the observation is clipped to the space


def test_divergence_at_the_bound_by_monkeypatched_state():
    """A state just inside 1e9 scores its (huge) quadratic cost; just outside, −1e7 and terminated."""
    quiet = OUChannel(kappa=1.0, sigma=0.0)
    env = make(disturbance=OUDisturbance(zdot=quiet, phidot=quiet, thetadot=quiet))
    u = env.unwrapped
    env.reset(seed=0)
    u._x = np.array([[0.9e9, 0.0, 0.0, 0.0, 0.0, 0.0]])  # z does not enter the dynamics
    _, r, term, _, _ = env.step(ZERO)
    assert not term
    assert r == pytest.approx(-0.01 * 0.1 * 0.9e9**2, rel=1e-12)
    u._x = np.array([[1.1e9, 0.0, 0.0, 0.0, 0.0, 0.0]])
    obs, r, term, _, _ = env.step(ZERO)
    assert term is True and r == -1e7
    assert obs[0] == np.float32(1e9)


def test_non_finite_state_diverges():
    env = make()
    env.reset(seed=0)
    env.unwrapped._x = np.array([[0.0, np.nan, 0.0, 0.0, 0.0, 0.0]])
    obs, r, term, _, _ = env.step(ZERO)
    assert term is True and r == -1e7
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)


# ---------------------------------------------------------------- rendering

def test_render_none_by_default():
    env = make()
    env.reset(seed=0)
    assert env.render() is None


def test_bad_render_mode_raises():
    with pytest.raises(ValueError, match="render_mode"):
        FIPWCEnv(render_mode="human")


def test_rgb_array_frame():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[:2] == (400, 600)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # background, cart, beam, tip...
    assert np.mean(np.all(frame == 255, axis=-1)) < 0.99  # not blank white
    # the frame follows the state: the pendulum leaning changes the picture
    env.unwrapped._x = np.array([[0.0, 0.0, 0.5, 0.0, 0.8, 0.0]])
    assert not np.array_equal(env.render(), frame)


def test_render_geometry_matches_the_lagrangian_kinematics():
    """½ Σ m |v|² of the drawn cart, beam midpoint and tip equals the model's ½ q̇ᵀ M q̇."""
    p = PlantParams()
    rng = np.random.default_rng(2)
    for _ in range(10):
        x = rng.normal(0, 1, 6)
        v = np.zeros(6)
        v[[0, 2, 4]] = x[[1, 3, 5]]  # d/dt of the positions
        h = 1e-6
        up, down = geometry(x + h * v, p), geometry(x - h * v, p)
        vel = {k: (up[k] - down[k]) / (2 * h) for k in ("cart", "mid", "tip")}
        T_draw = 0.5 * (p.m_c * vel["cart"] @ vel["cart"] + p.m_b * vel["mid"] @ vel["mid"]
                        + p.m_t * vel["tip"] @ vel["tip"])
        qd = x[[1, 3, 5]]
        T_model = 0.5 * qd @ mass_matrix(x, p)[0] @ qd
        assert T_draw == pytest.approx(T_model, rel=1e-7)
    g = geometry(np.zeros(6), p)
    np.testing.assert_allclose(g["tip"], [0.0, p.l + p.L])


def test_render_fps_follows_the_time_step():
    """A video of the env plays in real time (it played at half speed at 50 fps and 100 steps/s)."""
    assert make().unwrapped.metadata["render_fps"] == 100
    assert make(sim=SimParams(dt=0.02)).unwrapped.metadata["render_fps"] == 50
