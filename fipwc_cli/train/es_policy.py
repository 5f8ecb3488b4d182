r"""The ES policy: a small MLP actor ``a = tanh(W₂ act(W₁ f + b₁) + b₂)`` as one flat weight vector θ.

:func:`layer_shapes`, :func:`init_theta` and :func:`unflatten` map θ to the layers; :class:`PopulationMLP` runs
a whole population (C candidates × R runs) in the batch engine at once; :func:`to_sb3` saves one θ as an SB3 TD3
model whose actor computes exactly this MLP (the file format of DDPG/TD3/SAC). The search itself is
:mod:`fipwc_cli.train.es`.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from fipwc_cli import policy_inputs as feats
from fipwc_cli.controllers.base import Controller, ForwardsHooks
from fipwc_cli.controllers.mlp import MLP
from fipwc_cli.sim.scenario import Scenario


def layer_shapes(d_in: int, hidden: list[int]) -> list[tuple[int, int]]:
    sizes = [d_in, *hidden, 1]
    return [(sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1)]


def n_params(shapes) -> int:
    return sum(i * o + o for i, o in shapes)


def init_theta(shapes, rng: np.random.Generator) -> np.ndarray:
    """Hidden layers ~ U(±1/√fan_in) (torch's Linear default); the output layer 0, so the first policy
    is the base law itself (or F = 0 without one)."""
    parts = []
    for j, (i, o) in enumerate(shapes):
        b = 1.0 / np.sqrt(i)
        last = j == len(shapes) - 1
        parts += [np.zeros(i * o) if last else rng.uniform(-b, b, i * o), np.zeros(o)]
    return np.concatenate(parts)


def unflatten(theta: np.ndarray, shapes) -> list[tuple[np.ndarray, np.ndarray]]:
    """θ (..., n) → [(W (..., in, out), b (..., out))] per layer."""
    out, k = [], 0
    lead = theta.shape[:-1]
    for i, o in shapes:
        W = theta[..., k:k + i * o].reshape(*lead, i, o)
        k += i * o
        b = theta[..., k:k + o]
        k += o
        out.append((W, b))
    return out


class PopulationMLP(ForwardsHooks, Controller):
    """Batch controller for C candidates × R runs (rows ``c·R + r``), each candidate with its own weights."""

    def __init__(self, thetas: np.ndarray, shapes, act: str, features, u_map, steps: int, runs: int) -> None:
        self.mlp = MLP(unflatten(np.asarray(thetas), shapes), act)
        self.C, self.R = thetas.shape[0], runs
        self.history = feats.History(features, steps)
        self.u_map = u_map
        self.name = "es-population"

    @property
    def hook_target(self):
        return self.u_map  # the contract's hooks reach the action map: a residual's base law

    def reset(self, n: int) -> None:
        self.history.reset(n)
        super().reset(n)

    def actions(self, f: np.ndarray) -> np.ndarray:
        return self.mlp.forward(f)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        a = self.actions(self.history.inputs(x))
        self.history.record(x, a)
        return self.u_map(x, a)


def to_sb3(theta: np.ndarray, cfg: DictConfig, sc: Scenario, shapes):
    """An SB3 TD3 model whose actor computes exactly this MLP (its critic is an unused stub).

    Building it seeds numpy's global generator (SB3's ``set_random_seed``), which CMA-ES samples from: the
    training loop builds it at the same moments in every run, so a run and its resumption stay identical."""
    import torch
    from stable_baselines3 import TD3

    from fipwc_cli.builders import action_map
    from fipwc_cli.train.vecenv import FIPWCVecEnv

    a = cfg.agent
    amap = action_map(cfg)
    env = FIPWCVecEnv(sc, 1, 0, features=list(a.features))  # only its spaces are used
    from fipwc_cli.train.features import PolicyInputs

    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}[a.activation]
    model = TD3("MlpPolicy", env, seed=int(cfg.seed), device="cpu", verbose=0, buffer_size=1,
                policy_kwargs={"net_arch": {"pi": [int(h) for h in a.actor_layers], "qf": [8]}, "activation_fn": act,
                               "features_extractor_class": PolicyInputs,
                               "features_extractor_kwargs": {"features": [str(f) for f in a.features],
                                                             "action_map": amap.to_dict()}})
    linears = [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for lin, (W, b) in zip(linears, unflatten(theta, shapes), strict=True):
            lin.weight.copy_(torch.as_tensor(W.T, dtype=torch.float32))
            lin.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
    model.actor_target.load_state_dict(model.actor.state_dict())
    env.close()
    return model
