"""A batched SB3 ``VecEnv`` over the engine's chunk (``train.n_envs``): a view of
:class:`fipwc_cli.sim.episodes.Episodes`, the rows that the Gymnasium env and vector env are views of too.

All N episodes advance as one kernel call per simulation step, instead of N Python env objects.
Each env j runs its own episodes; its e-th episode replays run ``e·N + j`` of the training stream seed
``stream_seed`` (plant draw and OU
gusts exactly as ``fipwc/FIPWC-v0`` with ``reset(seed=stream_seed, options={"run": e·N + j})``,
tested bit for bit), so training is reproducible and never touches the evaluation seeds. With
``variants=("paper", "no_zdot")`` (``agent.scenarios``) env j runs ``variants[j % len(variants)]``: half
the envs then train without the ż drift, as the paper's "no d_ż" rows are scored.

Per decision, with action ``a`` (N, 1) (an SB3 actor's, in [−1, 1]; anything else is applied as the
Gymnasium env applies it):

1. ``u = ActionMap(x, a)`` (plain ``a · scale``, unclipped, or residual ``base(x) + scale · clip(a, ±1)``),
   saturated by the kernel: ``F = clip(u, ±F_max)`` (no limit: ``F = u``);
2. ``action_repeat`` simulation steps with ``a`` held (the OU sample drawn and added per step);
3. the training reward :func:`fipwc_cli.train.aids.shape_reward` of the paper's rewards summed over the
   repeat (scaled, penalised, floored: the one implementation of the aids);
4. observation: the policy inputs of :mod:`fipwc_cli.policy_inputs` at the new state.

Episodes end on divergence (``dones`` with no truncation flag) or after ``sim.steps`` simulation
steps (``infos[i]["TimeLimit.truncated"] = True``), with ``infos[i]["terminal_observation"]``
and the next episode's first observation returned, as SB3 expects. ``infos[i]["episode"]``
carries the finished episode's *paper* return (unscaled) and its length in decisions.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from fipwc_cli import policy_inputs as feats
from fipwc_cli.controllers.action import PlainMap
from fipwc_cli.sim.episodes import Episodes
from fipwc_cli.sim.scenario import Scenario
from fipwc_cli.streams import TRAIN_STREAM_BASE  # noqa: F401 - re-exported (training's stream seeds)
from fipwc_cli.train.aids import shape_reward


class FIPWCVecEnv(VecEnv):
    """N FIPWC episodes stepped together (module docstring). ``action_fn(x, a) → u`` is the action map
    (:func:`fipwc_cli.builders.action_function`); None is the plain ``u = a · sim.action_scale``."""

    def __init__(self, sc: Scenario, n_envs: int, stream_seed: int, features=feats.RAW, action_fn=None,
                 action_repeat: int = 1, reward_scale: float = 1.0, reward_clip: float | None = None,
                 reward_log: float | None = None,
                 action_penalty: float = 0.0, variants=("paper",), monitor: str | Path | None = None) -> None:
        if int(n_envs) < 1:
            raise ValueError(f"train.n_envs must be a positive integer, got {n_envs}")
        if int(action_repeat) < 1:
            raise ValueError(f"agent.aids.action_repeat must be a positive integer, got {action_repeat}")
        self.sc = sc
        self.features = feats.check(features)
        scale = float(sc.sim.action_scale)
        self._u = action_fn or PlainMap(scale)
        self.stream_seed = int(stream_seed)
        self.repeat = int(action_repeat)
        self.reward_scale = float(reward_scale)
        self.reward_clip = reward_clip
        self.reward_log = reward_log
        self.action_penalty = float(action_penalty)
        n = int(n_envs)
        d = feats.dim(self.features)
        obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.render_mode = None
        super().__init__(n, obs_space, act_space)
        self.steps = sc.sim.steps
        self.variants = tuple(variants)
        self.ep = Episodes(sc, n, self.stream_seed, self.variants)
        self.x_prev = np.zeros((n, 6))
        self.a_prev = np.zeros(n)
        self.ret = np.zeros(n)
        self.decisions = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros(n)
        self._t0 = time.time()
        self._monitor = None
        if monitor is not None:
            self._monitor = open(monitor, "a", buffering=1)
            if self._monitor.tell() == 0:
                self._monitor.write("#" + json.dumps({"t_start": self._t0, "env_id": "FIPWCVecEnv"}) + "\n")
                self._monitor.write("r,l,t\n")

    # -- episodes -------------------------------------------------------------------------------
    def run_of(self, j: int, e: int) -> int:
        """The stream run index of env j's e-th episode."""
        return self.ep.run_of(j, e)

    @property
    def x(self) -> np.ndarray:
        return self.ep.x

    @property
    def k(self) -> np.ndarray:
        return self.ep.k

    @property
    def episode(self) -> np.ndarray:
        return self.ep.episode

    @property
    def params(self):
        return self.ep.params

    def _start(self, idx: np.ndarray) -> None:
        self.ep.start(idx)
        self.x_prev[idx] = 0.0
        self.a_prev[idx] = 0.0
        self.ret[idx] = 0.0
        self.decisions[idx] = 0

    def _obs(self, idx=None) -> np.ndarray:
        sl = slice(None) if idx is None else idx
        return feats.compute(self.features, self.x[sl], self.x_prev[sl], self.a_prev[sl], self.k[sl], self.steps)

    def reset(self) -> np.ndarray:
        self._start(np.arange(self.num_envs))
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._obs()

    # -- stepping -------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs).copy()

    def step_wait(self):
        n = self.num_envs
        a = self._actions
        rew = np.zeros(n)
        running = np.ones(n, dtype=bool)
        diverged = np.zeros(n, dtype=bool)
        for _ in range(self.repeat):
            x_before = self.x.copy()
            r, div = self.ep.step(self._u(x_before, a), running)
            rew += r
            self.x_prev = np.where(running[:, None], x_before, self.x_prev)
            diverged |= div
            running = running & ~div & (self.k < self.steps)
            if not running.any():
                break
        self.a_prev = np.clip(a, -1.0, 1.0)  # the last_action input, as a policy records its (clipped) output
        self.ret += rew
        self.decisions += 1
        obs = self._obs()
        done = diverged | (self.k >= self.steps)
        infos: list[dict] = [{} for _ in range(n)]
        ended = np.flatnonzero(done)
        for j in ended:
            info = infos[j]
            info["terminal_observation"] = obs[j].copy()
            info["TimeLimit.truncated"] = bool(not diverged[j])
            info["episode"] = {"r": float(self.ret[j]), "l": int(self.decisions[j]),
                               "t": round(time.time() - self._t0, 6)}
            if self._monitor is not None:
                self._monitor.write(f"{self.ret[j]:.6f},{int(self.decisions[j])},{time.time() - self._t0:.6f}\n")
        if len(ended):
            self._start(ended)
            obs[ended] = self._obs(ended)
        shaped = shape_reward(rew, a, self.reward_scale, self.reward_clip, self.action_penalty, self.reward_log)
        return obs, shaped.astype(np.float32), done, infos

    # -- VecEnv plumbing ------------------------------------------------------------------------
    def close(self) -> None:
        if self._monitor is not None:
            self._monitor.close()
            self._monitor = None

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def seed(self, seed=None):
        """Episodes are keyed by ``stream_seed`` and the run index; SB3's seed does not change them."""
        return [None] * self.num_envs
