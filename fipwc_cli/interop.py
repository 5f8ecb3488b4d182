"""fipwc policies in the field's own loops: SB3's ``model.predict`` on the Gymnasium env.

A fipwc policy is trained on its own inputs (``agent.features``: the state, its change since the last step,
the last action, ...; 18 numbers for the shipped ones) and may act through an action map (a residual on a
classical law: ``u = base(x) + scale·a``). :class:`PolicyInputs` wraps ``fipwc/FIPWC-v0`` so that both are the
env's: its observations are the policy's inputs, and an action ``a ∈ [−1, 1]`` is turned into the policy's force
``u``, exactly as ``fipwc evaluate`` does::

    import gymnasium as gym
    from stable_baselines3 import DDPG
    from fipwc_cli.interop import PolicyInputs, model_file

    path = model_file("shipped:ddpg")
    model, env = DDPG.load(path), PolicyInputs(gym.make("fipwc/FIPWC-v0"), path)
    obs, _ = env.reset(seed=0, options={"run": 3})      # run 3 of study seed 0, as `fipwc mc` draws it
    action, _ = model.predict(obs, deterministic=True)

``model.predict`` computes in float32, so its rollouts equal ``fipwc evaluate PATH controller.precision=float32``
run for run (tested to 1e-9); fipwc's default float64 evaluation rounds otherwise, and the closed loop amplifies
that to up to 0.2% on a run (tested to 0.5% on 20 runs).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from fipwc_cli import policy_inputs as feats


def model_file(spec: str | Path) -> Path:
    """The model file of ``spec``: a path, an rl-zoo3 run folder, or ``shipped:NAME`` (the policies fipwc ships)."""
    from fipwc_cli.controllers.policy import resolve_path

    return resolve_path(str(spec))


class PolicyInputs(gym.Wrapper):
    """``fipwc/FIPWC-v0`` as the policy in ``model`` sees and commands it (module docstring)."""

    def __init__(self, env: gym.Env, model: str | Path) -> None:
        from fipwc_cli.builders import build_base_law
        from fipwc_cli.controllers.policy import load_policy_controller

        super().__init__(env)
        sc = env.unwrapped.scenario  # the env's own scenario: a residual's base law is built for it
        self.policy = load_policy_controller(str(model_file(model)), sc.sim, sc.reward, precision="float32",
                                             build_base=lambda conf: build_base_law(conf, sc))
        d = feats.dim(self.policy.features)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _inputs(self) -> np.ndarray:
        return self.policy.inputs(self.env.unwrapped.state[None])[0]

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        self.policy.reset(1)
        return self._inputs(), info

    def step(self, action):
        x = self.env.unwrapped.state[None]
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(1), -1.0, 1.0)
        self.policy.history.record(x, a)
        u = float(self.policy.action_map(x, a)[0])
        _, r, term, trunc, info = self.env.unwrapped.step_force(u)
        return self._inputs(), r, term, trunc, info


def zoo_hyperparams(algo: str = "td3") -> Path:
    """The rl-zoo3 hyperparameter file fipwc ships for ``fipwc/FIPWC-v0`` (``--conf-file``), per algorithm."""
    p = Path(__file__).with_name("hyperparams") / f"{algo}.yml"
    if not p.is_file():
        have = sorted(f.stem for f in p.parent.glob("*.yml"))
        raise FileNotFoundError(f"no rl-zoo3 hyperparameters for {algo!r}; fipwc ships {have}")
    return p
