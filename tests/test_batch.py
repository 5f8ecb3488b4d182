"""The batch engine against the single Gymnasium env, chunk invariance, CRN and divergence."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import fipwc_cli
from fipwc_cli.controllers.linear import LinearFeedback, PDGains, pd, zero
from fipwc_cli.disturbances import OUDisturbance, Uncertainty
from fipwc_cli.model.params import PlantParams, SimParams
from fipwc_cli.sim.batch import rollout
from fipwc_cli.sim.episode import episode
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec
from tests.helpers import PredictorAdapter

# 100 steps keeps the tests quick; F_max = 16 N (a power of two) so that the env's action u / F_max,
# scaled back by F_max, is exactly u and env and batch can be compared bit for bit.
SHORT = SimParams(duration=1.0, F_max=16.0)


def scenario(sim=SHORT, **dist):
    d = OUDisturbance()
    if dist:
        d = dataclasses.replace(d, **dist)
    return Scenario(PlantParams(), d, Uncertainty(), sim, RewardSpec())


PD = pd(PDGains(kp_phi=2.0, kd_phi=0.2, kp_theta=1.0, kd_theta=0.1, kp_z=-0.5, kd_z=-0.5))


@pytest.mark.parametrize("run", [0, 5, 17])
def test_batch_equals_single_env_run_by_run(run):
    sc = scenario()
    res = rollout(PD, sc, 7, np.arange(0, 20), record=True)
    env = gym.make(fipwc_cli.ENV_ID, sim=SHORT).unwrapped
    obs, info = env.reset(seed=7, options={"run": run})
    for name, v in info["params"].items():
        assert v == res.params[name][run]
    adapter = PredictorAdapter(PD, SHORT.F_max)
    total, k = 0.0, 0
    while True:
        u = PD(env.state[None])  # full-precision state, as the batch engine sees it
        a = np.clip(u / SHORT.F_max, -1, 1)
        _, r, term, trunc, _ = env.step(a)
        total += r
        k += 1
        np.testing.assert_array_equal(env.state, res.trajectory["x"][run, k])  # bit for bit
        assert r == res.trajectory["reward"][run, k - 1]
        if term or trunc:
            break
    assert k == res.steps[run]
    assert total == res.reward[run]
    assert adapter.predict(obs)[0].shape == (1,)


def test_no_disturbance_from_rest_scores_exactly_zero():
    none = {c: dataclasses.replace(getattr(OUDisturbance(), c), enabled=False) for c in ("zdot", "phidot", "thetadot")}
    res = rollout(PD, scenario(sim=SimParams(), **none), 0, np.arange(5), record=True)
    assert np.all(res.reward == 0.0) and np.all(res.trajectory["x"] == 0.0)


def test_zero_force_nominal_plant_with_disturbances_stays_bounded():
    sc = Scenario(PlantParams(), OUDisturbance(), Uncertainty(enabled=False), SimParams(), RewardSpec())
    res = rollout(zero(), sc, 0, np.arange(20), record=True)
    assert not res.diverged.any()
    x = res.trajectory["x"]
    # Bounded, not upright: d_ż's per-step velocity kicks swing the pendulum over (measured: angles up to
    # ~2 turns, rates ~30 rad/s, cart ~6 m in 10 s), but nothing grows without bound.
    assert np.all(np.isfinite(x)) and np.abs(x).max() < 100.0


def test_results_do_not_depend_on_chunking():
    sc = scenario()
    whole = rollout(PD, sc, 3, np.arange(30))
    parts = [rollout(PD, sc, 3, np.arange(a, b)) for a, b in ((0, 7), (7, 8), (8, 30))]
    np.testing.assert_array_equal(whole.reward, np.concatenate([p.reward for p in parts]))
    np.testing.assert_array_equal(whole.max_abs_phi_deg, np.concatenate([p.max_abs_phi_deg for p in parts]))


def test_common_random_numbers_across_controllers_and_scenarios():
    a = rollout(PD, scenario(), 11, np.arange(12), record=True)
    b = rollout(zero(), scenario(), 11, np.arange(12), record=True)
    no_z = scenario(zdot=dataclasses.replace(OUDisturbance().zdot, enabled=False))
    c = rollout(zero(), no_z, 11, np.arange(12), record=True)
    for k in a.params:
        np.testing.assert_array_equal(a.params[k], b.params[k])
        np.testing.assert_array_equal(a.params[k], c.params[k])
    np.testing.assert_array_equal(a.trajectory["disturbance"], b.trajectory["disturbance"])
    np.testing.assert_array_equal(a.trajectory["disturbance"][..., 1:], c.trajectory["disturbance"][..., 1:])
    assert np.all(c.trajectory["disturbance"][..., 0] == 0.0)
    assert not np.array_equal(a.reward, b.reward)


def test_same_seed_same_output_different_seed_different_output():
    r1 = rollout(PD, scenario(), 5, np.arange(8))
    r2 = rollout(PD, scenario(), 5, np.arange(8))
    r3 = rollout(PD, scenario(), 6, np.arange(8))
    np.testing.assert_array_equal(r1.reward, r2.reward)
    assert not np.any(r1.reward == r3.reward)


def test_divergence_scored_by_the_paper_rule_and_no_nan():
    # A destabilising feedback with no force limit drives some runs past 1e9.
    sim = SimParams(duration=2.0, F_max=1e30)
    sc = scenario(sim=sim)
    bad = LinearFeedback(np.array([0, 0, -5e3, 0, -5e3, 0]), "unstable")
    res = rollout(bad, sc, 0, np.arange(10), record=True)
    assert res.diverged.all()
    for i in range(10):
        n = res.steps[i]
        assert n < sim.steps
        r = res.trajectory["reward"][i, :n]
        assert r[-1] == -1e7
        assert res.reward[i] == pytest.approx(r.sum())
        assert np.all(res.trajectory["reward"][i, n:] == 0.0)
    for arr in (res.reward, res.max_abs_phi_deg, res.max_abs_theta_deg, res.max_abs_z, res.rms_force,
                res.max_abs_force, res.saturated_frac):
        assert np.all(np.isfinite(arr))
    assert np.all(np.abs(res.trajectory["x"]) <= 1e9)


def test_saturated_fraction_and_force_stats():
    sim = SimParams(duration=1.0, F_max=0.05)
    res = rollout(PD, scenario(sim=sim), 0, np.arange(6), record=True)
    F = res.trajectory["force"]
    assert np.all(np.abs(F) <= 0.05 + 1e-15)
    np.testing.assert_allclose(res.rms_force, np.sqrt((F**2).mean(axis=1)))
    np.testing.assert_allclose(res.max_abs_force, np.abs(F).max(axis=1))
    sat = np.isclose(np.abs(F), 0.05).mean(axis=1)
    np.testing.assert_allclose(res.saturated_frac, sat)
    assert res.saturated_frac.mean() > 0.1


def test_episode_table_rows_follow_the_documented_convention():
    sc = scenario()
    traj, res = episode(PD, sc, 2, 4)
    assert len(traj) == SHORT.steps + 1
    assert traj["t"].iloc[0] == 0.0 and traj["force"].iloc[0] == 0.0
    np.testing.assert_allclose(traj["t"].iloc[-1], 1.0)
    assert traj["reward"].sum() == pytest.approx(res.reward[0])
    # row k's reward is scored on row k's (post-step) state and force
    w = np.array(RewardSpec().weights)
    k = 10
    x = traj.loc[k, ["z", "zdot", "phi", "phidot", "theta", "thetadot"]].to_numpy()
    assert traj.loc[k, "reward"] == pytest.approx(-0.01 * (w @ x**2 + 0.1 * traj.loc[k, "force"] ** 2))
