"""The training aids, implemented once: the shaped training reward of a decision, used by the batched
training env (:mod:`fipwc_cli.train.vecenv`) and by the single Gymnasium env's wrapper
(:mod:`fipwc_cli.train.wrappers`). Evaluation never uses them: it scores the paper's reward.

``shaped = max(reward_scale · Σ r_k − action_penalty · clip(a, ±1)², −reward_clip)``, with Σ r_k the paper's rewards
of the decision's ``action_repeat`` simulation steps; the floor only when ``reward_clip`` is set.
"""

from __future__ import annotations

import numpy as np


def shape_reward(rew, a, reward_scale: float = 1.0, reward_clip: float | None = None, action_penalty: float = 0.0):
    """The shaped training reward (module docstring) of summed paper rewards ``rew`` for actions ``a``
    (arrays (N,) or scalars)."""
    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    shaped = reward_scale * np.asarray(rew, dtype=np.float64) - action_penalty * a * a
    if reward_clip is not None:
        shaped = np.maximum(shaped, -reward_clip)
    return shaped
