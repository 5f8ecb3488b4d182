"""The numpy MLP that replaces torch for small actors: it must act as ``model.predict`` does (to 1e-6)."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC, TD3

import fipwc_cli
from fipwc_cli.controllers.mlp import BLOCK, MAX_WIDTH, from_sb3_actor
from fipwc_cli.model.params import SimParams
from fipwc_cli.transition import RewardSpec
from tests.helpers import from_model

ACT = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU}


def model(cls=TD3, layers=(64, 64), act="relu", scale=None, **kw):
    env = gym.make(fipwc_cli.ENV_ID)
    m = cls("MlpPolicy", env, seed=3, device="cpu", buffer_size=1, learning_starts=0,
            policy_kwargs={"net_arch": list(layers), "activation_fn": ACT[act]}, **kw)
    if scale is not None:  # weights larger than SB3's initial ones (its output layer starts small)
        with torch.no_grad():
            for p in m.policy.actor.parameters():
                p.copy_(torch.randn_like(p) * scale)
    return m


def inputs(n=2500, seed=0):
    return np.random.default_rng(seed).normal(0, 1.5, (n, 6)).astype(np.float32)


def exact(m, obs, sac):
    """The actor's action in float64 torch: the reference both float32 torch and numpy approximate."""
    actor = m.policy.actor
    import copy

    a64 = copy.deepcopy(actor).double()
    with torch.no_grad():
        t = torch.as_tensor(obs, dtype=torch.float64)
        out = torch.tanh(a64.mu(a64.latent_pi(t))) if sac else a64.mu(t)
    return out.numpy()[:, 0]


@pytest.mark.parametrize("cls, layers, act, scale", [
    (TD3, (64, 64), "relu", None), (TD3, (16,), "tanh", None), (TD3, (32, 8), "elu", None),
    (TD3, (MAX_WIDTH,), "relu", None), (SAC, (64, 64), "relu", None),
    (TD3, (64, 64), "relu", 0.3), (TD3, (16,), "tanh", 0.5)])
def test_numpy_actor_is_the_actor(cls, layers, act, scale):
    """numpy equals the float64 actor to round-off; float32 torch (predict) is within its own float32 error."""
    m = model(cls, layers, act, scale)
    mlp = from_sb3_actor(m.policy.actor, cls is SAC)
    assert mlp is not None
    obs = inputs()
    got = mlp.actions(obs)
    np.testing.assert_allclose(got, exact(m, obs, cls is SAC), rtol=1e-12, atol=1e-12)
    want = m.predict(obs, deterministic=True)[0][:, 0].astype(np.float64)
    # float32 rounds each of ~64 products and sums by 2^-24 ≈ 6e-8: 1e-6 holds for SB3-sized weights; the
    # deliberately large random weights (scale) make pre-activations ~10x larger, and torch's error with them.
    tol = 1e-6 if scale is None else 1e-5
    np.testing.assert_allclose(got, want, rtol=tol, atol=tol)


@pytest.mark.parametrize("name", ["ddpg", "best"])
def test_shipped_policies_act_as_predict_on_their_own_states(name):
    """The shipped models, on the states and inputs of 20 real episodes: within 1e-6 of model.predict."""
    from fipwc_cli.controllers.policy import load_sb3_model
    from fipwc_cli.disturbances import OUDisturbance, Uncertainty
    from fipwc_cli.model.params import PlantParams
    from fipwc_cli.sim.batch import rollout
    from fipwc_cli.sim.scenario import Scenario

    m, _ = load_sb3_model(f"shipped:{name}")
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(), SimParams(duration=3.0), RewardSpec())
    ctrl = from_model(m, sc.sim, sc.reward)
    seen = []
    ctrl_call = ctrl.actions
    ctrl.actions = lambda f: (seen.append(f.copy()), ctrl_call(f))[1]
    rollout(ctrl, sc, 0, np.arange(20))
    obs = np.concatenate(seen[::10])
    want = m.predict(obs, deterministic=True)[0][:, 0].astype(np.float64)
    np.testing.assert_allclose(ctrl.mlp.actions(obs), want, rtol=1e-6, atol=1e-6)


def test_wide_or_unusual_actors_stay_in_torch():
    assert from_sb3_actor(model(layers=(MAX_WIDTH + 1,)).policy.actor, False) is None
    assert from_sb3_actor(model(SAC, use_sde=True).policy.actor, True) is None


def test_policy_controller_uses_numpy_and_keeps_torch_as_a_fallback():
    m = model()
    sim, reward = SimParams(), RewardSpec()
    fast = from_model(m, sim, reward)
    assert fast.mlp is not None
    slow = from_model(m, sim, reward)
    slow.mlp = None
    x = inputs(700).astype(np.float64)
    fast.reset(700)
    slow.reset(700)
    np.testing.assert_allclose(fast(x), slow(x), rtol=1e-6, atol=1e-5)


def test_a_row_does_not_depend_on_its_batch():
    mlp = from_sb3_actor(model().policy.actor, False)
    obs = inputs(3 * BLOCK + 5)
    whole = mlp.actions(obs)
    for a, b in ((0, 1), (1, 700), (700, 2100), (2100, len(obs))):
        np.testing.assert_array_equal(mlp.actions(obs[a:b]), whole[a:b])


@pytest.mark.parametrize("cls, layers, act, kw", [(TD3, (64, 64), "relu", {}), (TD3, (16,), "tanh", {}),
                                                  (SAC, (32, 32), "elu", {}), (SAC, (16,), "relu", {"use_sde": True}),
                                                  (TD3, (MAX_WIDTH + 1,), "relu", {})])
def test_file_read_straight_into_numpy_equals_the_loaded_model(tmp_path, cls, layers, act, kw):
    """load_policy_controller reads a plain MLP's weights from the file without building the model; the result
    is the same computation as wrapping the loaded model. Files it cannot read that way load the model."""
    from fipwc_cli.controllers.policy import load_sb3_model
    from tests.helpers import load_policy

    m = model(cls, layers, act, scale=0.2, **kw)
    path = tmp_path / "m.zip"
    m.save(path)
    sim, reward = SimParams(), RewardSpec()
    light = load_policy(str(path), sim, reward)
    full = from_model(load_sb3_model(str(path))[0], sim, reward)
    plain = not kw and max(layers) <= MAX_WIDTH
    assert (light.actor is None) == plain
    assert (light.mlp is None) == (full.mlp is None) == (not plain)
    x = inputs(300).astype(np.float64)
    light.reset(300)
    full.reset(300)
    np.testing.assert_array_equal(light(x), full(x))
