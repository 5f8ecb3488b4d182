"""Training-only aids for the single Gymnasium env (off in evaluation, which always uses the paper's reward
and divergence rule). The reward aids are :func:`fipwc_cli.train.aids.shape_reward`, shared with the batched env.

* ``reward_scale``: multiply each reward by a constant.
* ``reward_clip``: floor each (scaled) reward, so a −1e7 divergence step does not
  swamp the critic's targets.
* ``terminate_angle_deg``: end the episode early when |φ| or |θ| exceeds it,
  with reward ``terminate_penalty`` for that step (a fallen pendulum teaches little).
* ``action_repeat``: hold each action for k simulation steps and return the summed reward
  (one agent decision per k·dt). At dt = 0.01 s one action barely moves the state, so the
  critic cannot tell actions apart; repeating makes their effect visible. Evaluation still
  applies the policy at every step (100 Hz), as the paper does.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from fipwc_cli.train.aids import shape_reward


class TrainingAids(gym.Wrapper):
    def __init__(self, env: gym.Env, reward_scale: float = 1.0, reward_clip: float | None = None,
                 terminate_angle_deg: float | None = None, terminate_penalty: float = 0.0,
                 action_repeat: int = 1) -> None:
        super().__init__(env)
        if action_repeat < 1:
            raise ValueError(f"agent.aids.action_repeat must be >= 1, got {action_repeat}")
        self.action_repeat = action_repeat
        self.reward_scale = reward_scale
        self.reward_clip = reward_clip
        self.limit = None if terminate_angle_deg is None else math.radians(terminate_angle_deg)
        self.terminate_penalty = terminate_penalty

    def step(self, action):
        r = 0.0
        for _ in range(self.action_repeat):
            obs, ri, term, trunc, info = self.env.step(action)
            r += ri
            if term or trunc:
                break
        r = float(shape_reward(r, 0.0, self.reward_scale, self.reward_clip))
        if self.limit is not None and not term and (abs(obs[2]) > self.limit or abs(obs[4]) > self.limit):
            term, r = True, float(self.terminate_penalty)
            info = {**info, "early_termination": True}
        return obs, float(np.float64(r)), term, trunc, info
