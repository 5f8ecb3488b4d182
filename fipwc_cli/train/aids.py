"""The training aids, implemented once: the shaped training reward of a decision, used by the batched
training env (:mod:`fipwc_cli.train.vecenv`) and by the single Gymnasium env's wrapper
(:mod:`fipwc_cli.train.wrappers`). Evaluation never uses them: it scores the paper's reward.

``shaped = max(reward_scale · R − action_penalty · clip(a, ±1)², −reward_clip)``, with R = Σ r_k the paper's rewards
of the decision's ``action_repeat`` simulation steps; the floor only when ``reward_clip`` is set. With
``reward_log = c₀`` the decision's cost c = −R is compressed first, ``R ← −c₀ · log(1 + c / c₀)``: the same for
c ≪ c₀, logarithmic above. Why: a quiet run without d_ż costs about 0.005 per decision and a run with d_ż about
2.5, so a critic fitted to both cannot resolve the quiet runs' force cost, and the actor keeps a residual force
there that PD does not spend (docs/training.md, "DDPG in 10 minutes").
"""

from __future__ import annotations

import numpy as np


def shape_reward(rew, a, reward_scale: float = 1.0, reward_clip: float | None = None, action_penalty: float = 0.0,
                 reward_log: float | None = None):
    """The shaped training reward (module docstring) of summed paper rewards ``rew`` for actions ``a``
    (arrays (N,) or scalars)."""
    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    rew = np.asarray(rew, dtype=np.float64)
    if reward_log is not None:
        rew = -reward_log * np.log1p(np.maximum(-rew, 0.0) / reward_log)
    shaped = reward_scale * rew - action_penalty * a * a
    if reward_clip is not None:
        shaped = np.maximum(shaped, -reward_clip)
    return shaped
