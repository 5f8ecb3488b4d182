"""``gymnasium.make_vec("fipwc/FIPWC-v0", num_envs=N, vectorization_mode="vector_entry_point", ...)``: N FIPWC
envs as one Gymnasium ``VectorEnv``, stepped in one kernel call (a view of :class:`fipwc_cli.sim.episodes.Episodes`).

Sub-env ``j`` equals ``fipwc/FIPWC-v0`` bit for bit: after ``reset(seed=s)``, its ``e``-th episode is the single
env's ``reset(seed=s, options={"run": e·N + j})``, with the same observations, rewards, ``terminated`` and
``truncated`` flags, with and without a force limit, actions beyond ±1 included (the same action-to-force rule,
:func:`fipwc_cli.sim.episodes.action_to_force`). Autoreset is Gymnasium's default ``NEXT_STEP``: the step after
an episode ends resets that sub-env (its action is ignored, its reward is 0). Keyword arguments are the single
env's (config-group names, dicts of overrides, or dataclasses).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from fipwc_cli.sim.episodes import Episodes
from fipwc_cli.transition import action_to_force, observe


class FIPWCVectorEnv(VectorEnv):
    """N FIPWC envs (module docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, plant=None, disturbance=None, uncertainty=None, sim=None, reward=None,
                 render_mode: str | None = None) -> None:
        from fipwc_cli.builders import scenario_from_arguments

        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs}")
        if render_mode is not None:
            raise ValueError("the vector env renders nothing: use render_mode=None (the single env renders)")
        self.scenario = scenario_from_arguments(plant=plant, disturbance=disturbance, uncertainty=uncertainty,
                                                sim=sim, reward=reward)
        self.num_envs = int(num_envs)
        b = np.float32(self.scenario.reward.bound)
        self.single_observation_space = spaces.Box(-b, b, shape=(6,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-b, b, shape=(self.num_envs, 6), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.num_envs, 1), dtype=np.float32)
        self.render_mode = None
        self._ep: Episodes | None = None
        self._ended = np.zeros(self.num_envs, dtype=bool)

    def _obs(self) -> np.ndarray:
        return observe(self._ep.ch.x_next, self.scenario.reward.bound)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start every sub-env's first episode of stream ``seed`` (a fresh random seed when None)."""
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**63))
        self._ep = Episodes(self.scenario, self.num_envs, int(seed))
        self._ep.start(np.arange(self.num_envs))
        self._ended[:] = False
        return self._obs(), {}

    def step(self, actions):
        if self._ep is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a.tolist()}")
        ep = self._ep
        restart = np.flatnonzero(self._ended)
        if len(restart):
            ep.start(restart)
        running = ~self._ended
        y_restart = ep.y[restart].copy()  # a sub-env that only resets this step does not step its OU state
        r, diverged = ep.step(action_to_force(a, self.scenario.sim.action_scale), running)
        ep.y[restart] = y_restart
        terminated = diverged
        truncated = running & ~diverged & (ep.k >= ep.steps)
        self._ended = terminated | truncated
        r = np.where(running, r, 0.0)
        return self._obs(), r, terminated, truncated, {}
