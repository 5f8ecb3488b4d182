"""One specification test per rule that a planted bug broke while only the golden numbers
noticed. Each states the rule from the paper or the docs and checks it against hand-made numbers, so no
regeneration of the goldens (`--update`) could hide a change of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fipwc_cli.disturbances import OUChannel, OUDisturbance, Uncertainty, draw_runs
from fipwc_cli.kernel import Chunk, transition
from fipwc_cli.model.integrators import rk4_step
from fipwc_cli.model.params import UNCERTAIN, PlantParams, SimParams
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.transition import RewardSpec

P, SPEC = PlantParams(), RewardSpec()


def _chunk(ou_on=(True, True, True)):
    """One run at rest, nominal plant, OU processes with the given channels on (a = 0 after one update)."""
    chans = [OUChannel(kappa=10.0, sigma=1.0, enabled=on) for on in ou_on]
    sc = Scenario(P, OUDisturbance(zdot=chans[0], phidot=chans[1], thetadot=chans[2]), Uncertainty(enabled=False),
                  SimParams(F_max=None), SPEC)
    return Chunk(sc, P, np.full((1, 1, 3), 0.7))


@pytest.mark.parametrize("channel, state", [(0, 1), (1, 3), (2, 5)])
def test_each_ou_sample_is_added_to_its_own_rate_state(channel, state):
    """The paper: the disturbance samples are added to ż, φ̇ and θ̇ (in that order) after each step. At rest with
    F = 0 the RK4 step stays at rest exactly, so the next state is the sample on that one rate, nothing else."""
    on = [False, False, False]
    on[channel] = True
    ch = _chunk(tuple(on))
    ch.advance(np.zeros(1), 0)
    want = np.zeros(6)
    want[state] = ch.y[0, channel]
    assert want[state] != 0.0
    np.testing.assert_array_equal(ch.x[0], want)


def test_the_sample_is_added_after_the_rk4_step_not_before():
    """x_{k+1} = RK4(x_k, F_k) + y_k: a sample on φ̇ at rest leaves φ at exactly 0 after the step (added before
    the step, RK4 would integrate it into φ ≈ y·dt)."""
    y = np.array([[0.0, 0.3, 0.0]])
    xn, _, _ = transition(np.zeros((1, 6)), 0.0, P, y, 0.01, SPEC)
    assert xn[0, 2] == 0.0 and xn[0, 3] == 0.3
    x0 = np.array([[0.0, 0.0, 0.1, 0.2, -0.1, 0.0]])
    xn, _, _ = transition(x0, 1.5, P, y, 0.01, SPEC)
    np.testing.assert_array_equal(xn[0], rk4_step(x0[0], 1.5, P, 0.01) + np.array([0, 0, 0, 0.3, 0, 0]))


def test_run_i_of_study_s_draws_from_the_stream_keyed_by_s_and_i():
    """Common random numbers: run i of study seed s draws its 5 parameter normals, then its OU normals step by
    step, from numpy's PCG64 seeded with SeedSequence([s, i]), and from nothing else."""
    seed, runs, steps = 77, np.array([0, 5, 123]), 4
    pxi, oxi = draw_runs(seed, runs, steps)
    for j, i in enumerate(runs):
        g = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, int(i)])))
        np.testing.assert_array_equal(pxi[j], g.standard_normal(len(UNCERTAIN)))
        np.testing.assert_array_equal(oxi[j], g.standard_normal((steps, 3)))


def test_a_relu_actor_is_evaluated_with_relu():
    """SB3's default activation is ReLU: a saved actor's numpy copy must apply max(0, ·), not tanh."""
    import torch

    from fipwc_cli.controllers.mlp import from_sb3_state_dict

    W1, b1 = torch.tensor([[2.0], [-1.0]]), torch.tensor([0.5, 0.0])
    W2, b2 = torch.tensor([[1.0, 1.0]]), torch.tensor([0.0])
    state = {"actor.mu.0.weight": W1, "actor.mu.0.bias": b1, "actor.mu.2.weight": W2, "actor.mu.2.bias": b2}
    mlp = from_sb3_state_dict(state, torch.nn.ReLU, sac=False)
    f = np.array([[1.0], [-2.0]])
    # hidden relu([2f + 0.5, -f]) then the sum, then the actor's tanh: by hand
    want = np.tanh(np.array([max(2.5, 0) + max(-1.0, 0), max(-3.5, 0) + max(2.0, 0)]))
    np.testing.assert_allclose(mlp.actions(f.astype(np.float32)), want, rtol=1e-12)


def test_feature_scales_are_the_documented_ones():
    """The input scales are part of every trained policy (its weights were learned on them): state divided by
    (1, 1, π, 10, π, 10), delta by (0.01, 0.1, 0.05, 0.5, 0.05, 0.5), angles, last action and time as they are."""
    from fipwc_cli.policy_inputs import compute

    x = np.array([[0.2, -0.4, 0.3, 2.0, -0.6, 5.0]])
    xp = np.array([[0.1, -0.3, 0.25, 1.5, -0.55, 4.0]])
    f = compute(["state", "angles", "delta", "last_action", "time"], x, xp, np.array([0.25]), 30, 120)
    want = [0.2, -0.4, 0.3 / math.pi, 0.2, -0.6 / math.pi, 0.5,
            math.sin(0.3), math.cos(0.3), math.sin(-0.6), math.cos(-0.6),
            0.1 / 0.01, -0.1 / 0.1, 0.05 / 0.05, 0.5 / 0.5, -0.05 / 0.05, 1.0 / 0.5,
            0.25, 30 / 120]
    np.testing.assert_allclose(f[0], want, rtol=1e-6)  # float32 inputs


def test_a_residual_policy_applies_its_recorded_scale():
    """The shipped DDPG policy is F = PD(x) + 10 N · a(f) (its model file records the scale): the force it asks
    for is its base law's plus exactly 10 N times its own action."""
    from fipwc_cli.builders import build_base_law
    from tests.helpers import load_policy

    sim = SimParams()
    ctrl = load_policy("shipped:ddpg", sim, SPEC)
    recorded = _ddpg_action_map()
    assert recorded.scale == 10.0 and recorded.base["name"] == "pd"
    base = build_base_law(recorded.base, Scenario(P, OUDisturbance(), Uncertainty(), sim, SPEC))
    x = np.array([[0.01, 0.02, 0.05, -0.1, 0.03, 0.2], [0.0, 0.1, -0.2, 0.3, 0.1, -0.4]])
    ctrl.reset(2)
    a = ctrl.actions(ctrl.inputs(x))
    ctrl.reset(2)
    np.testing.assert_allclose(ctrl(x), base(x) + 10.0 * a, rtol=1e-12)


def _ddpg_action_map():
    from stable_baselines3.common.save_util import load_from_zip_file

    from fipwc_cli.controllers.policy import model_inputs, resolve_path

    data, _, _ = load_from_zip_file(str(resolve_path("shipped:ddpg")), device="cpu", print_system_info=False)
    return model_inputs(data["policy_kwargs"])[1]


def test_a_plain_policy_keeps_the_action_bound_it_trained_with(tmp_path):
    """A plain policy trained with F_max = 12 N commands 12 N per unit action under any other limit (its model
    file records the bound), not the evaluating sim's F_max."""
    from fipwc_cli.builders import policy_from_model
    from fipwc_cli.train.run import train
    from fipwc_cli.validate import compose

    d = train(compose(["agent=td3", "sim.F_max=12", "agent.total_timesteps=60", "agent.learning_starts=50",
                       "train.eval_freq=1000", "train.eval_runs=2", "sim.duration=0.2", "train.progress=false",
                       "train.tensorboard=false", "agent.features=[state]", "agent.residual.base=null",
                       f"train.out_dir={tmp_path}"]))
    from fipwc_cli.controllers.policy import load_sb3_model

    model, _ = load_sb3_model(str(d / "model.zip"))
    sc = Scenario(P, OUDisturbance(), Uncertainty(), SimParams(F_max=20.0), SPEC)
    ctrl = policy_from_model(model, sc)
    x = np.array([[0.0, 0.0, 0.4, 0.0, 0.0, 0.0]])
    ctrl.reset(1)
    a = ctrl.actions(ctrl.inputs(x))
    ctrl.reset(1)
    np.testing.assert_allclose(ctrl(x), 12.0 * a, rtol=1e-12)
