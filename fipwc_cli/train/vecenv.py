"""A batched SB3 ``VecEnv`` over the project's own step kernel (``train.n_envs``).

All N episodes advance as one (N, 6) call of :func:`fipwc_cli.transition.transition` per
simulation step, instead of N Python env objects. Each env j runs its own episodes; its e-th
episode replays run ``e·N + j`` of the training stream seed ``stream_seed`` (plant draw and OU
gusts exactly as ``fipwc/FIPWC-v0`` with ``reset(seed=stream_seed, options={"run": e·N + j})``,
tested bit for bit), so training is reproducible and never touches the evaluation seeds. With
``variants=("paper", "no_zdot")`` (``agent.scenarios``) env j runs ``variants[j % len(variants)]``: half
the envs then train without the ż drift, as the paper's "no d_ż" rows are scored.

Per decision, with action ``a`` (N, 1) in [−1, 1]:

1. ``u = ActionMap(x, a)`` (plain ``a·F_max`` or residual ``base(x) + scale·a``), ``F = clip(u, ±F_max)``;
2. ``action_repeat`` simulation steps with that force held (the OU sample drawn and added per step);
3. reward ``reward_scale · Σ r_k`` (the paper's per-step reward summed over the repeat), floored at
   ``−reward_clip`` only when that aid is set, minus ``action_penalty · a²`` (keeps a residual small
   where the critic has not seen larger actions; 0 by default);
4. observation: the policy inputs of :mod:`fipwc_cli.features` at the new state.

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

from fipwc_cli import features as feats
from fipwc_cli.controllers.action import ActionMap
from fipwc_cli.controllers.base import saturate
from fipwc_cli.disturbances import draw_runs
from fipwc_cli.sim.batch import Scenario, variant
from fipwc_cli.transition import transition

TRAIN_STREAM_BASE = 1_000_000
"""Training episodes use stream seed ``TRAIN_STREAM_BASE + seed``: disjoint from ``fipwc mc``'s seed 0,
the tuning seed 1000 and the validation seed 10000."""


class FIPWCVecEnv(VecEnv):
    """N FIPWC episodes stepped together (module docstring)."""

    def __init__(self, sc: Scenario, n_envs: int, stream_seed: int, features=feats.RAW,
                 action_map: ActionMap | None = None, action_repeat: int = 1, reward_scale: float = 1.0,
                 reward_clip: float | None = None, action_penalty: float = 0.0,
                 variants=("paper",), monitor: str | Path | None = None) -> None:
        if int(n_envs) < 1:
            raise ValueError(f"train.n_envs must be a positive integer, got {n_envs}")
        if int(action_repeat) < 1:
            raise ValueError(f"agent.aids.action_repeat must be a positive integer, got {action_repeat}")
        self.sc = sc
        self.features = feats.check(features)
        self.action_map = action_map or ActionMap()
        self._u = self.action_map.build(sc.plant, sc.sim, sc.reward)
        self.stream_seed = int(stream_seed)
        self.repeat = int(action_repeat)
        self.reward_scale = float(reward_scale)
        self.reward_clip = reward_clip
        self.action_penalty = float(action_penalty)
        n = int(n_envs)
        d = feats.dim(self.features)
        obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.render_mode = None
        super().__init__(n, obs_space, act_space)
        self.steps = sc.sim.steps
        # Env j runs scenario variants[j % len(variants)]: only the OU channels' on/off mask differs.
        self.variants = tuple(variants)
        a_, c_, s_, _ = sc.disturbance.coefficients(sc.sim.dt)
        on = np.stack([variant(sc, self.variants[j % len(self.variants)]).disturbance.coefficients(sc.sim.dt)[3]
                       for j in range(n)])
        self._ou = (a_, c_, s_, on)
        self._y0 = np.stack([variant(sc, self.variants[j % len(self.variants)]).disturbance.initial(1)[0]
                             for j in range(n)])
        self.episode = np.zeros(n, dtype=np.int64)  # episodes started per env
        self._pxi = np.zeros((n, 5))
        self._oxi = np.zeros((n, self.steps, 3))
        self.x = np.zeros((n, 6))
        self.x_prev = np.zeros((n, 6))
        self.a_prev = np.zeros(n)
        self.y = np.zeros((n, 3))
        self.k = np.zeros(n, dtype=np.int64)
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
        self.params = None

    # -- episodes -------------------------------------------------------------------------------
    def run_of(self, j: int, e: int) -> int:
        """The stream run index of env j's e-th episode."""
        return e * self.num_envs + j

    def _start(self, idx: np.ndarray) -> None:
        runs = np.array([self.run_of(int(j), int(self.episode[j])) for j in idx], dtype=np.int64)
        pxi, oxi = draw_runs(self.stream_seed, runs, self.steps)
        self._pxi[idx], self._oxi[idx] = pxi, oxi
        self.episode[idx] += 1
        self.params = self.sc.uncertainty.apply(self.sc.plant, self._pxi)
        self.x[idx] = 0.0
        self.x_prev[idx] = 0.0
        self.a_prev[idx] = 0.0
        self.y[idx] = self._y0[idx]
        self.k[idx] = 0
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
        self._actions = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)

    def step_wait(self):
        n, sc, dt = self.num_envs, self.sc, self.sc.sim.dt
        a = self._actions
        rew = np.zeros(n)
        running = np.ones(n, dtype=bool)
        diverged = np.zeros(n, dtype=bool)
        rows = np.arange(n)
        for _ in range(self.repeat):
            F, _ = saturate(self._u(self.x, a), sc.sim.F_max)
            self.y = sc.disturbance.step(self.y, self._oxi[rows, np.minimum(self.k, self.steps - 1)], dt, self._ou)
            xn, r, div = transition(self.x, F, self.params, self.y, dt, sc.reward)
            rew += np.where(running, r, 0.0)
            ok = running & ~div
            self.x_prev = np.where(running[:, None], self.x, self.x_prev)
            self.x = np.where(ok[:, None], xn, self.x)
            diverged |= running & div
            self.k += running
            running = ok & (self.k < self.steps)
            if not running.any():
                break
        self.a_prev = a.copy()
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
        shaped = self.reward_scale * rew - self.action_penalty * a * a
        if self.reward_clip is not None:
            shaped = np.maximum(shaped, -self.reward_clip)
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
